//! What a controller may be told of its episode's future: the push force and the reference
//! speed of each control step ahead, as the environment will draw them. Only the clairvoyant
//! planner asks for it (`MpcSettings::clairvoyant`), for the suite's ceiling (which test
//! episodes can be ridden at all); the environment fills it (`env/rider/foresight.rs`) from a
//! copy of the rider's random stream, so its own draws are those of a rider never asked.

/// The next control steps of an episode, index 0 the step about to be taken.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Foresight {
    /// The push force held over each step (N, +x forward; 0 without a push).
    pub force: Vec<f64>,
    /// The reference wheel speed over each step (rad/s).
    pub omega: Vec<f64>,
}

impl Foresight {
    /// A foresight of `steps` control steps: no push, no reference speed yet.
    pub fn with_steps(steps: usize) -> Foresight {
        Foresight {
            force: vec![0.0; steps],
            omega: vec![0.0; steps],
        }
    }

    /// Control steps it covers.
    pub fn steps(&self) -> usize {
        self.force.len()
    }

    /// The push force over step k ahead: 0 past what it covers.
    pub fn force_at(&self, k: usize) -> f64 {
        self.force.get(k).copied().unwrap_or(0.0)
    }

    /// The reference speed over step k ahead: the last it covers past its end, `otherwise`
    /// where it covers nothing.
    pub fn omega_at(&self, k: usize, otherwise: f64) -> f64 {
        self.omega.get(k).or(self.omega.last()).copied().unwrap_or(otherwise)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn past_its_end_a_foresight_holds_no_push_and_the_last_speed() {
        let mut f = Foresight::with_steps(3);
        f.force[1] = 40.0;
        f.omega = vec![1.0, 1.0, 2.0];
        assert_eq!((f.force_at(1), f.force_at(5)), (40.0, 0.0));
        assert_eq!((f.omega_at(0, 9.0), f.omega_at(7, 9.0)), (1.0, 2.0));
        assert_eq!(Foresight::default().omega_at(0, 9.0), 9.0);
    }
}
