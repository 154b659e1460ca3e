//! DAgger's rollout driver (Ross, Gordon & Bagnell 2011): the learner and the scripted class
//! expert both look at every step; the step is driven by the expert with probability `beta`
//! and by the learner otherwise, and it is always labelled with the expert's class. Aggregating
//! those frames teaches the learner what to do in the states its own mistakes lead to.

use super::expert::Expert;
use super::{Decision, Driver, Source, View};
use crate::data::codec::ActionClass;
use crate::learn::policy::Policy;
use crate::sim::rng::Pcg64;
use std::sync::Arc;

pub struct DaggerDriver {
    learner: Arc<Policy>,
    expert: Expert,
    /// Probability that the expert drives a step.
    pub beta: f64,
    rng: Pcg64,
    seed: u64,
    label: Option<ActionClass>,
    decision: Option<Decision>,
}

impl DaggerDriver {
    /// `seed` makes the expert/learner coin flips reproducible (reset per episode from it).
    pub fn new(learner: Arc<Policy>, expert: Expert, beta: f64, seed: u64) -> DaggerDriver {
        DaggerDriver { learner, expert, beta: beta.clamp(0.0, 1.0), rng: Pcg64::from_seed(seed), seed, label: None, decision: None }
    }
}

impl Driver for DaggerDriver {
    fn source(&self) -> Source {
        Source::Autopilot
    }

    fn privileged(&self) -> bool {
        true
    }

    fn reset(&mut self) {
        self.expert.reset();
        self.seed = self.seed.wrapping_add(1);
        self.rng = Pcg64::from_seed(self.seed);
        self.label = None;
        self.decision = None;
    }

    fn act(&mut self, view: &View<'_>, _dt: f64) -> anyhow::Result<[f64; 3]> {
        let teacher = self.expert.act_class(view.privileged_world()?);
        let decision = self.learner.decide(view.obs, view.sensors)?;
        self.label = Some(teacher);
        self.decision = Some(decision);
        let driven = if self.rng.uniform(0.0, 1.0) < self.beta { teacher } else { decision.class };
        Ok(driven.action())
    }

    fn decision(&self) -> Option<Decision> {
        self.decision
    }

    fn label(&self) -> Option<ActionClass> {
        self.label
    }

    fn settings(&self) -> serde_json::Value {
        serde_json::json!({ "dagger": { "beta": self.beta, "learner": self.learner.path.display().to_string(), "expert": self.expert.config } })
    }
}
