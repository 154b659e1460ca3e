//! numpy's `Generator(PCG64(SeedSequence(seed)))`, bit for bit: the stream Gymnasium's
//! `reset(seed=…)` draws the track from (fact sheet §3).

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const POOL_SIZE: usize = 4;
const PCG_MULT: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;

/// numpy's `SeedSequence(seed)` without spawn keys, reduced to what PCG64 needs.
pub fn seed_sequence_state(seed: u64) -> [u64; 4] {
    let mut entropy = vec![seed as u32];
    if seed >> 32 != 0 {
        entropy.push((seed >> 32) as u32);
    }
    let mut hash_const = INIT_A;
    let mut hashmix = |value: u32| {
        let mut v = value ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_A);
        v = v.wrapping_mul(hash_const);
        v ^ (v >> 16)
    };
    let mix = |x: u32, y: u32| {
        let r = MIX_MULT_L.wrapping_mul(x).wrapping_sub(MIX_MULT_R.wrapping_mul(y));
        r ^ (r >> 16)
    };
    let mut pool = [0u32; POOL_SIZE];
    for (i, p) in pool.iter_mut().enumerate() {
        *p = hashmix(entropy.get(i).copied().unwrap_or(0));
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let h = hashmix(pool[src]);
                pool[dst] = mix(pool[dst], h);
            }
        }
    }
    let mut hash_const = INIT_B;
    let mut words = [0u32; 8];
    for (j, w) in words.iter_mut().enumerate() {
        let mut v = pool[j % POOL_SIZE] ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_B);
        v = v.wrapping_mul(hash_const);
        *w = v ^ (v >> 16);
    }
    std::array::from_fn(|k| u64::from(words[2 * k]) | (u64::from(words[2 * k + 1]) << 32))
}

/// numpy's PCG64 (XSL-RR 128/64) with the `Generator` methods CarRacing uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pcg64 {
    state: u128,
    inc: u128,
    /// The high half of the last u64 that a 32-bit draw split (numpy's `has_uint32` and
    /// `uinteger`): the next 32-bit draw takes it instead of a new u64.
    uint32_half: Option<u32>,
}

impl Pcg64 {
    /// `Generator(PCG64(SeedSequence(seed)))`.
    pub fn from_seed(seed: u64) -> Self {
        let w = seed_sequence_state(seed);
        let initstate = (u128::from(w[0]) << 64) | u128::from(w[1]);
        let initseq = (u128::from(w[2]) << 64) | u128::from(w[3]);
        let mut rng = Pcg64 { state: 0, inc: (initseq << 1) | 1, uint32_half: None };
        rng.advance();
        rng.state = rng.state.wrapping_add(initstate);
        rng.advance();
        rng
    }

    /// The raw 128-bit state and increment, as numpy's `bit_generator.state` shows them.
    pub fn state(&self) -> (u128, u128) {
        (self.state, self.inc)
    }

    fn advance(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    pub fn next_u64(&mut self) -> u64 {
        self.advance();
        let hi = (self.state >> 64) as u64;
        let lo = self.state as u64;
        (hi ^ lo).rotate_right((hi >> 58) as u32)
    }

    /// numpy's `pcg64_next32`: the low half of a new u64, keeping the high half for the next call.
    pub fn next_u32(&mut self) -> u32 {
        if let Some(half) = self.uint32_half.take() {
            return half;
        }
        let next = self.next_u64();
        self.uint32_half = Some((next >> 32) as u32);
        next as u32
    }

    /// `Generator.random()`: a double in [0, 1) from the top 53 bits.
    pub fn random(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `Generator.uniform(low, high)`, evaluated in numpy's order.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.random()
    }

    /// `Generator.integers(n)` for a small `n`: numpy's 32-bit Lemire method on [`Pcg64::next_u32`]
    /// (so a second call, e.g. `domain_randomize`'s colours on a reset that continues the
    /// stream, takes the half the first one left).
    pub fn integers(&mut self, n: u32) -> u32 {
        debug_assert!(n > 0);
        let range = n - 1;
        if range == 0 {
            return 0;
        }
        let excl = u64::from(range) + 1;
        let mut m = u64::from(self.next_u32()) * excl;
        let mut leftover = m as u32;
        if u64::from(leftover) < excl {
            let threshold = ((u32::MAX - range) as u64 % excl) as u32;
            while leftover < threshold {
                m = u64::from(self.next_u32()) * excl;
                leftover = m as u32;
            }
        }
        (m >> 32) as u32
    }
}
