//! The paper's piecewise reward (Algorithm 1).

/// The form of the not-visible term.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NotVisibleForm {
    /// As printed: `R_nv * exp(-beta * t_nv)`. Its magnitude shrinks as the
    /// loss grows, the opposite of what the paper's text wants.
    Paper,
    /// `R_nv * (1 - exp(-t_nv / growth_ticks))`: the penalty grows with the
    /// length of the loss towards `R_nv`, as the text describes.
    Growing,
}

/// Reward constants, from the scenario (the paper's Table I names).
#[derive(Clone, Debug, PartialEq)]
pub struct RewardSpec {
    /// `R_c`, the reward on a collision (negative).
    pub collision: f64,
    /// `R_i`, the reward when a building blocks the line of sight (negative).
    pub occlusion: f64,
    /// `R_v^c`, the distance constant of the visible reward.
    pub visible_distance: f64,
    /// `h_v^c`, the height constant of the visible reward.
    pub visible_height: f64,
    /// `R_nv`, the not-visible constant (negative).
    pub not_visible: f64,
    /// `beta`, the time constant of the paper's not-visible term.
    pub beta: f64,
    /// Which not-visible term to use.
    pub not_visible_form: NotVisibleForm,
    /// Time constant of the growing form, ticks.
    pub growth_ticks: f64,
    /// Floor on the horizontal distance in `R_v^c / dist`, metres.
    pub distance_floor_m: f64,
}

/// Which branch of Algorithm 1 a step took.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RewardBranch {
    /// The UAV is inside a building.
    Collision,
    /// A building blocks the line from the UAV to the target.
    Occluded,
    /// The target is in the footprint and in sight.
    Visible,
    /// None of the above: the target is outside the footprint.
    NotVisible,
}

/// What the environment knows about one step, for the reward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepFacts {
    /// The UAV is inside some building.
    pub collided: bool,
    /// Some building blocks the line of sight.
    pub occluded: bool,
    /// The target is inside the footprint.
    pub in_footprint: bool,
    /// Horizontal UAV-target distance, metres.
    pub dist_xy_m: f64,
    /// UAV altitude, metres.
    pub alt_m: f64,
}

impl RewardSpec {
    /// Algorithm 1: the first matching branch wins. `t_nv` is the counter of
    /// ticks without sight; it is updated here exactly as the algorithm does
    /// (incremented on every branch but `Visible`, where it resets, and
    /// incremented *before* the not-visible term is computed).
    pub fn reward(&self, facts: &StepFacts, t_nv: &mut u32) -> (f64, RewardBranch) {
        if facts.collided {
            *t_nv += 1;
            return (self.collision, RewardBranch::Collision);
        }
        if facts.occluded {
            *t_nv += 1;
            return (self.occlusion, RewardBranch::Occluded);
        }
        if facts.in_footprint {
            *t_nv = 0;
            let r = self.visible_distance / facts.dist_xy_m.max(self.distance_floor_m)
                + self.visible_height / facts.alt_m.max(self.distance_floor_m);
            return (r, RewardBranch::Visible);
        }
        *t_nv += 1;
        let t = f64::from(*t_nv);
        let r = match self.not_visible_form {
            // Below -746 the exponential is 0 in f64 (the least subnormal
            // is e^-744.4): the same product without the call, for the
            // long losses where the paper's penalty has long vanished.
            NotVisibleForm::Paper => match -self.beta * t {
                x if x < -746.0 => self.not_visible * 0.0,
                x => self.not_visible * x.exp(),
            },
            NotVisibleForm::Growing => self.not_visible * (1.0 - (-t / self.growth_ticks).exp()),
        };
        (r, RewardBranch::NotVisible)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(form: NotVisibleForm) -> RewardSpec {
        RewardSpec {
            collision: -1500.0,
            occlusion: -50.0,
            visible_distance: 3500.0,
            visible_height: 2000.0,
            not_visible: -10.0,
            beta: 2.0,
            not_visible_form: form,
            growth_ticks: 20.0,
            distance_floor_m: 1.0,
        }
    }

    fn facts(collided: bool, occluded: bool, in_footprint: bool, dist: f64, alt: f64) -> StepFacts {
        StepFacts {
            collided,
            occluded,
            in_footprint,
            dist_xy_m: dist,
            alt_m: alt,
        }
    }

    fn check(
        form: NotVisibleForm,
        f: StepFacts,
        t_nv_before: u32,
        expected: (f64, RewardBranch),
        t_nv_after: u32,
    ) {
        let mut t_nv = t_nv_before;
        let (r, branch) = spec(form).reward(&f, &mut t_nv);
        assert_eq!(branch, expected.1, "{f:?}");
        assert!(
            (r - expected.0).abs() < 1e-9,
            "{f:?}: {r} != {}",
            expected.0
        );
        assert_eq!(t_nv, t_nv_after, "{f:?}");
    }

    #[test]
    fn first_matching_branch_wins() {
        use NotVisibleForm::Paper;
        // Collision beats everything, even a target in the footprint.
        check(
            Paper,
            facts(true, true, true, 2.0, 10.0),
            3,
            (-1500.0, RewardBranch::Collision),
            4,
        );
        // Occlusion beats visibility.
        check(
            Paper,
            facts(false, true, true, 2.0, 10.0),
            0,
            (-50.0, RewardBranch::Occluded),
            1,
        );
        // Visible: 3500 / 2 + 2000 / 10 = 1950, and t_nv resets.
        check(
            Paper,
            facts(false, false, true, 2.0, 10.0),
            7,
            (1950.0, RewardBranch::Visible),
            0,
        );
        // The distance floor: 3500 / 1 + 2000 / 20 = 3600.
        check(
            Paper,
            facts(false, false, true, 0.0, 20.0),
            0,
            (3600.0, RewardBranch::Visible),
            0,
        );
        // Not visible, printed form: t_nv becomes 1 first, so -10 e^-2.
        check(
            Paper,
            facts(false, false, false, 30.0, 10.0),
            0,
            (-10.0 * (-2.0f64).exp(), RewardBranch::NotVisible),
            1,
        );
    }

    #[test]
    fn growing_form_grows_and_paper_form_shrinks() {
        let f = facts(false, false, false, 30.0, 10.0);
        let mut prev_paper = f64::NEG_INFINITY;
        let mut prev_growing = f64::INFINITY;
        for before in 0..50 {
            let mut t = before;
            let (p, _) = spec(NotVisibleForm::Paper).reward(&f, &mut t);
            let mut t = before;
            let (g, _) = spec(NotVisibleForm::Growing).reward(&f, &mut t);
            assert!(p >= prev_paper, "paper penalty shrinks in magnitude");
            assert!(g < prev_growing, "growing penalty grows in magnitude");
            assert!(g > -10.0 && p > -10.0);
            prev_paper = p;
            prev_growing = g;
        }
        check(
            NotVisibleForm::Growing,
            f,
            19,
            (-10.0 * (1.0 - (-1.0f64).exp()), RewardBranch::NotVisible),
            20,
        );
    }
}
