//! Value checks that TOML types cannot express. Each failure names the dotted key.

use crate::{Config, Method, SCHEMA_VERSION, SubgoalSpace};

/// A failed check: the dotted key and what is wrong with its value.
pub(crate) type Invalid = (String, String);

/// The longest HLPS window `hlps.window` accepts.
const MAX_HLPS_WINDOW: usize = 16;

/// The widest range of the GP kernel's log parameters `[hlps]` accepts.
const MAX_HLPS_LOG: f32 = 20.0;

/// The most triplets `hlps.gp_batch_size` accepts.
const MAX_HLPS_GP_BATCH: usize = 512;

fn fail(key: &str, reason: impl Into<String>) -> Invalid {
    (key.to_string(), reason.into())
}

fn positive(key: &str, value: f64) -> Result<(), Invalid> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(fail(
            key,
            format!("must be a finite number > 0, got {value}"),
        ))
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), Invalid> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(fail(
            key,
            format!("must be a finite number >= 0, got {value}"),
        ))
    }
}

fn unit_interval(key: &str, value: f64) -> Result<(), Invalid> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(fail(key, format!("must lie in [0, 1], got {value}")))
    }
}

fn at_least_one(key: &str, value: u64) -> Result<(), Invalid> {
    if value >= 1 {
        Ok(())
    } else {
        Err(fail(key, "must be at least 1, got 0"))
    }
}

impl Config {
    /// Checks every value that the types alone do not constrain.
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        if self.version != SCHEMA_VERSION {
            return Err(fail(
                "version",
                format!(
                    "this csr reads config version {SCHEMA_VERSION}, the file says {}",
                    self.version
                ),
            ));
        }
        if self.task.name.trim().is_empty() {
            return Err(fail("task.name", "must name a task (see `csr tasks`)"));
        }

        let h = &self.hierarchy;
        at_least_one("hierarchy.subgoal_interval", h.subgoal_interval as u64)?;
        positive("hierarchy.subgoal_range", h.subgoal_range.into())?;
        if h.correction_candidates < 2 {
            return Err(fail(
                "hierarchy.correction_candidates",
                "must be at least 2 (the stored subgoal and the achieved displacement)",
            ));
        }

        non_negative("hierarchy.segment_cost", h.segment_cost.into())?;

        let t = &self.td3;
        positive("td3.actor_lr", t.actor_lr)?;
        positive("td3.critic_lr", t.critic_lr)?;
        unit_interval("td3.discount", t.discount.into())?;
        unit_interval("td3.low_discount", t.low_discount.into())?;
        unit_interval("td3.tau", t.tau.into())?;
        positive("td3.tau", t.tau.into())?;
        at_least_one("td3.batch_size", t.batch_size as u64)?;
        at_least_one("td3.hidden", t.hidden as u64)?;
        non_negative("td3.policy_noise", t.policy_noise.into())?;
        non_negative("td3.noise_clip", t.noise_clip.into())?;
        at_least_one("td3.policy_delay", t.policy_delay as u64)?;
        non_negative("td3.low_exploration_noise", t.low_exploration_noise.into())?;
        non_negative(
            "td3.high_exploration_noise",
            t.high_exploration_noise.into(),
        )?;
        at_least_one("td3.low_buffer_size", t.low_buffer_size as u64)?;
        at_least_one("td3.high_buffer_size", t.high_buffer_size as u64)?;
        non_negative("td3.low_updates_per_step", t.low_updates_per_step.into())?;
        non_negative("td3.high_updates_per_step", t.high_updates_per_step.into())?;
        non_negative("td3.high_pre_tanh_penalty", t.high_pre_tanh_penalty.into())?;

        let r = &self.representation;
        at_least_one("representation.causal_dim", r.causal_dim as u64)?;
        if r.subgoal_space == SubgoalSpace::Xy && r.causal_dim != 2 {
            return Err(fail(
                "representation.causal_dim",
                format!(
                    "must be 2 with representation.subgoal_space = \"xy\", got {}",
                    r.causal_dim
                ),
            ));
        }
        if r.causal && r.non_causal_dim == 0 {
            return Err(fail(
                "representation.non_causal_dim",
                "must be at least 1 when representation.causal = true",
            ));
        }
        at_least_one("representation.hidden", r.hidden as u64)?;
        positive("representation.encoder_lr", r.encoder_lr)?;
        positive("representation.dynamics_lr", r.dynamics_lr)?;
        non_negative("representation.dyn_coef", r.dyn_coef.into())?;
        non_negative("representation.rec_coef", r.rec_coef.into())?;
        non_negative("representation.nce_coef", r.nce_coef.into())?;
        non_negative("representation.nce_offset", r.nce_offset.into())?;
        positive("representation.nce_temperature", r.nce_temperature.into())?;
        at_least_one("representation.nce_positives", r.nce_positives as u64)?;
        at_least_one("representation.nce_negatives", r.nce_negatives as u64)?;
        if !r.accepts_negative_pool(r.nce_negative_pool) {
            let pool = r.negative_pool_range();
            return Err(fail(
                "representation.nce_negative_pool",
                format!(
                    "must be 0 (each negative its own draw) or between nce_negatives and \
                     batch_size * nce_negatives ({} to {}), got {}",
                    pool.start(),
                    pool.end(),
                    r.nce_negative_pool
                ),
            ));
        }
        non_negative("representation.stb_coef", r.stb_coef.into())?;
        non_negative("representation.slowness_coef", r.slowness_coef.into())?;
        positive("representation.slowness_margin", r.slowness_margin.into())?;
        self.validate_method()?;
        unit_interval(
            "representation.priority_fraction",
            r.priority_fraction.into(),
        )?;
        at_least_one(
            "representation.update_every_episodes",
            r.update_every_episodes,
        )?;
        at_least_one(
            "representation.updates_per_round",
            r.updates_per_round as u64,
        )?;
        at_least_one("representation.batch_size", r.batch_size as u64)?;
        at_least_one("representation.dynamics_heads", r.dynamics_heads as u64)?;
        at_least_one(
            "representation.dynamics_head_dim",
            r.dynamics_head_dim as u64,
        )?;
        at_least_one("representation.token_hidden", r.token_hidden as u64)?;

        let e = &self.exploration;
        positive("exploration.rnd_lr", e.rnd_lr)?;
        at_least_one(
            "exploration.rnd_update_every_episodes",
            e.rnd_update_every_episodes,
        )?;
        at_least_one(
            "exploration.rnd_updates_per_round",
            e.rnd_updates_per_round as u64,
        )?;
        non_negative(
            "exploration.intrinsic_reward_max",
            e.intrinsic_reward_max.into(),
        )?;
        non_negative(
            "exploration.intrinsic_reward_scale",
            e.intrinsic_reward_scale.into(),
        )?;
        at_least_one("exploration.rnd_hidden", e.rnd_hidden as u64)?;
        at_least_one("exploration.rnd_output_dim", e.rnd_output_dim as u64)?;
        positive("exploration.count_cell_size", e.count_cell_size.into())?;
        positive("exploration.count_distance", e.count_distance.into())?;
        positive("exploration.count_extension", e.count_extension.into())?;
        unit_interval("exploration.count_probability", e.count_probability.into())?;
        unit_interval("exploration.count_decay", e.count_decay.into())?;

        let l = &self.learner;
        // With no margin, a learner that has paid for every step received grants no credit.
        at_least_one("learner.rate_margin_steps", l.rate_margin_steps)?;
        at_least_one("learner.eval_every_steps", l.eval_every_steps)?;
        at_least_one("learner.eval_episodes", l.eval_episodes as u64)?;
        positive("learner.eval_timeout_seconds", l.eval_timeout_seconds)?;
        at_least_one("learner.checkpoint_every_steps", l.checkpoint_every_steps)?;
        non_negative(
            "learner.checkpoint_every_minutes",
            l.checkpoint_every_minutes,
        )?;
        at_least_one(
            "learner.episode_store_episodes",
            l.episode_store_episodes as u64,
        )?;
        at_least_one(
            "learner.max_non_finite_rounds",
            u64::from(l.max_non_finite_rounds),
        )?;
        if !(1..=2).contains(&l.update_threads) {
            return Err(fail(
                "learner.update_threads",
                format!("must be 1 or 2, got {}", l.update_threads),
            ));
        }
        Ok(())
    }
}

impl Config {
    /// Holds the sections to what `method` is: CSR has no slowness term; LESSON has that term
    /// alone, in a learned subgoal space, with neither RND nor counts; HESS adds the stability
    /// term to LESSON's; HLPS reads LESSON's space through its GP, without the stability term
    /// or the off-policy correction; HRAC has the xy space
    /// and its adjacency network, with neither RND nor counts.
    fn validate_method(&self) -> Result<(), Invalid> {
        let r = &self.representation;
        let e = &self.exploration;
        match self.method {
            Method::Csr if r.slowness_coef != 0.0 => Err(fail(
                "representation.slowness_coef",
                format!(
                    "is LESSON's objective: must be 0 with method = \"csr\", got {}",
                    r.slowness_coef
                ),
            )),
            Method::Csr => Ok(()),
            Method::Lesson => {
                if r.stb_coef != 0.0 {
                    return Err(fail(
                        "representation.stb_coef",
                        "is CSR's, not LESSON's: must be 0 with method = \"lesson\" (HESS adds it)",
                    ));
                }
                self.validate_slowness_space()
            }
            Method::Hess => {
                self.validate_slowness_space()?;
                positive("representation.stb_coef", r.stb_coef.into())?;
                self.validate_hess()
            }
            Method::Hlps => {
                if r.stb_coef != 0.0 {
                    return Err(fail(
                        "representation.stb_coef",
                        "is CSR's and HESS's, not HLPS's: must be 0 with method = \"hlps\"",
                    ));
                }
                if self.hierarchy.off_policy_correction {
                    // The correction re-encodes states without the ones before them.
                    return Err(fail(
                        "hierarchy.off_policy_correction",
                        "needs a subgoal coordinate of one state alone: must be false with \
                         method = \"hlps\" (HLPS's code has no correction either)",
                    ));
                }
                self.validate_slowness_space()?;
                self.validate_hlps()
            }
            Method::Hrac => {
                if r.subgoal_space != SubgoalSpace::Xy {
                    return Err(fail(
                        "representation.subgoal_space",
                        "must be \"xy\" with method = \"hrac\" (its subgoal space is fixed)",
                    ));
                }
                let off = [("exploration.rnd", e.rnd), ("exploration.count", e.count)];
                if let Some((key, _)) = off.iter().find(|(_, on)| *on) {
                    return Err(fail(
                        key,
                        "is CSR's, not HRAC's: must be false with method = \"hrac\"",
                    ));
                }
                self.validate_adjacency()
            }
            Method::Sac => {
                let h = &self.hierarchy;
                let off = [
                    ("exploration.rnd", e.rnd),
                    ("exploration.count", e.count),
                    ("hierarchy.off_policy_correction", h.off_policy_correction),
                    ("hierarchy.hindsight_goals", h.hindsight_goals > 0),
                ];
                if let Some((key, _)) = off.iter().find(|(_, on)| *on) {
                    return Err(fail(
                        key,
                        "needs a hierarchy: must be false (or 0) with the flat method = \"sac\"",
                    ));
                }
                self.validate_sac()
            }
        }
    }

    /// LESSON's subgoal space, which HESS builds on: learned, by the slowness term, with none
    /// of CSR's other terms and neither RND nor eq. (13)'s counts.
    fn validate_slowness_space(&self) -> Result<(), Invalid> {
        let (r, e) = (&self.representation, &self.exploration);
        let method = self.method.name();
        let off = [
            ("representation.rec_coef", r.rec_coef != 0.0),
            ("representation.dyn_coef", r.dyn_coef != 0.0),
            ("representation.nce_coef", r.nce_coef != 0.0),
            ("exploration.rnd", e.rnd),
            ("exploration.count", e.count),
        ];
        if let Some((key, _)) = off.iter().find(|(_, on)| *on) {
            return Err(fail(
                key,
                format!("is CSR's, not {method}'s: must be 0 (or false) with method = {method:?}"),
            ));
        }
        positive("representation.slowness_coef", r.slowness_coef.into())?;
        if r.subgoal_space != SubgoalSpace::Learned {
            return Err(fail(
                "representation.subgoal_space",
                format!(
                    "must be \"learned\" with method = {method:?} (its subgoal space is learned)"
                ),
            ));
        }
        Ok(())
    }

    /// `[hess]`, checked for HESS only (other methods ignore the section).
    fn validate_hess(&self) -> Result<(), Invalid> {
        let h = &self.hess;
        positive("hess.candidate_distance", h.candidate_distance.into())?;
        non_negative("hess.push", h.push.into())?;
        non_negative("hess.potential_coef", h.potential_coef.into())?;
        unit_interval("hess.novelty_discount", h.novelty_discount.into())?;
        at_least_one("hess.novelty_every_episodes", h.novelty_every_episodes)?;
        non_negative("hess.late_stb_coef", h.late_stb_coef.into())?;
        at_least_one(
            "hess.success_window_episodes",
            h.success_window_episodes as u64,
        )
    }

    /// `[hlps]`, checked for HLPS only (other methods ignore the section).
    fn validate_hlps(&self) -> Result<(), Invalid> {
        let h = &self.hlps;
        if !(1..=MAX_HLPS_WINDOW).contains(&h.window) {
            return Err(fail(
                "hlps.window",
                format!("must be 1 to {MAX_HLPS_WINDOW} states, got {}", h.window),
            ));
        }
        at_least_one("hlps.gp_every_episodes", h.gp_every_episodes)?;
        at_least_one("hlps.gp_batch_size", h.gp_batch_size as u64)?;
        if h.gp_batch_size > MAX_HLPS_GP_BATCH {
            // The GP solves a (4 x batch)-square system per step.
            return Err(fail(
                "hlps.gp_batch_size",
                format!(
                    "must be at most {MAX_HLPS_GP_BATCH}, got {}",
                    h.gp_batch_size
                ),
            ));
        }
        positive("hlps.gp_lr", h.gp_lr)?;
        let ranges = [
            ("hlps.log_signal", h.log_signal, h.log_signal_range),
            ("hlps.log_length", h.log_length, h.log_length_range),
            ("hlps.log_noise", h.log_noise, h.log_noise_range),
        ];
        for (key, value, [low, high]) in ranges {
            if !(-MAX_HLPS_LOG..=MAX_HLPS_LOG).contains(&low)
                || !(-MAX_HLPS_LOG..=MAX_HLPS_LOG).contains(&high)
                || low > high
            {
                return Err(fail(
                    &format!("{key}_range"),
                    format!(
                        "must be two numbers within [-{MAX_HLPS_LOG}, {MAX_HLPS_LOG}], low \
                         first, got [{low}, {high}]"
                    ),
                ));
            }
            if !(low..=high).contains(&value) {
                return Err(fail(
                    key,
                    format!("must lie in {key}_range [{low}, {high}], got {value}"),
                ));
            }
        }
        // sigma^2 / gamma^2 at its smallest: K + sigma^2 I of a window of one repeated state
        // has no Cholesky factor in f64 much below 1e-16.
        let ratio = h.log_noise_range[0] - h.log_signal_range[1];
        if ratio < -MAX_HLPS_LOG {
            return Err(fail(
                "hlps.log_noise_range",
                format!(
                    "its low end must be at most {MAX_HLPS_LOG} below log_signal_range's high \
                     end, got {ratio}"
                ),
            ));
        }
        Ok(())
    }

    /// `[sac]`, checked for SAC only (other methods ignore the section).
    fn validate_sac(&self) -> Result<(), Invalid> {
        let s = &self.sac;
        at_least_one("sac.hidden", s.hidden as u64)?;
        positive("sac.actor_lr", s.actor_lr)?;
        positive("sac.critic_lr", s.critic_lr)?;
        positive("sac.alpha_lr", s.alpha_lr)?;
        unit_interval("sac.discount", s.discount.into())?;
        unit_interval("sac.tau", s.tau.into())?;
        positive("sac.tau", s.tau.into())?;
        at_least_one("sac.batch_size", s.batch_size as u64)?;
        at_least_one("sac.buffer_size", s.buffer_size as u64)?;
        positive("sac.updates_per_step", s.updates_per_step.into())?;
        positive("sac.initial_alpha", s.initial_alpha.into())?;
        if !s.target_entropy_per_dim.is_finite() {
            return Err(fail(
                "sac.target_entropy_per_dim",
                format!("must be a finite number, got {}", s.target_entropy_per_dim),
            ));
        }
        Ok(())
    }

    /// `[adjacency]`, checked for HRAC only (other methods ignore the section).
    fn validate_adjacency(&self) -> Result<(), Invalid> {
        let a = &self.adjacency;
        positive("adjacency.cell_size", a.cell_size.into())?;
        let k = a.k_steps(self.hierarchy.subgoal_interval);
        if k < 2 {
            return Err(fail(
                "adjacency.k",
                format!(
                    "must make k at least 2 (cells fewer than k steps apart are adjacent), got \
                     k = {k}{}",
                    if a.k == 0 {
                        " from hierarchy.subgoal_interval"
                    } else {
                        ""
                    }
                ),
            ));
        }
        positive("adjacency.margin_pos", a.margin_pos.into())?;
        if !(a.margin_neg.is_finite() && a.margin_neg > a.margin_pos) {
            return Err(fail(
                "adjacency.margin_neg",
                format!(
                    "must be a finite number above adjacency.margin_pos ({}), got {}",
                    a.margin_pos, a.margin_neg
                ),
            ));
        }
        non_negative("adjacency.loss_coef", a.loss_coef.into())?;
        at_least_one("adjacency.hidden", a.hidden as u64)?;
        at_least_one("adjacency.embedding_dim", a.embedding_dim as u64)?;
        positive("adjacency.lr", a.lr)?;
        at_least_one("adjacency.batch_size", a.batch_size as u64)?;
        at_least_one("adjacency.update_every_episodes", a.update_every_episodes)?;
        at_least_one("adjacency.updates_per_round", a.updates_per_round as u64)
    }
}
