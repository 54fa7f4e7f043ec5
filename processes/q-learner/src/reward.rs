//! The reinforcement signal R(t) = R_a(t) + R_b(t) of eq. 5: pain, pleasure and the push to
//! drive straight ahead.

use somnav_interfaces::Action;

/// R_a on a collision (pain).
pub const COLLISION: f32 = -1.0;
/// R_b for driving straight ahead.
pub const FORWARD: f32 = 0.1;
/// R_b for driving backward.
pub const BACKWARD: f32 = -0.8;

/// Eq. 5: R(t) for having chosen `action`, given whether the move collided.
///
/// R_a is −1 on a collision and 0 otherwise; R_b is +0.1 for straight ahead, −0.8 for backward,
/// and 0 for the turns, of which the paper says nothing. R_b follows the action chosen, so a
/// blocked forward move earns −1 + 0.1.
pub fn reward(action: Action, collided: bool) -> f32 {
    let r_a = if collided { COLLISION } else { 0.0 };
    let r_b = match action {
        Action::Forward => FORWARD,
        Action::Backward => BACKWARD,
        Action::TurnLeft | Action::TurnRight => 0.0,
    };
    r_a + r_b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq5_table() {
        assert_eq!(reward(Action::Forward, false), 0.1);
        assert_eq!(reward(Action::Backward, false), -0.8);
        assert_eq!(reward(Action::TurnLeft, false), 0.0);
        assert_eq!(reward(Action::TurnRight, false), 0.0);
        assert!((reward(Action::Forward, true) - (-0.9)).abs() < 1e-7);
        assert!((reward(Action::Backward, true) - (-1.8)).abs() < 1e-7);
        assert_eq!(reward(Action::TurnLeft, true), -1.0);
    }
}
