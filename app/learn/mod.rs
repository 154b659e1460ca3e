//! Models (candle): the paper's nets. Training and the policy build on them.

pub mod nets;
