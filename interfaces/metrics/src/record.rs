//! One completed step, as every metric sees it.

use somnav_interfaces::Action;

/// What one step produced: the action a(t) and its outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// The action a(t).
    pub action: Action,
    /// Whether it collided.
    pub collided: bool,
    /// R(t) of eq. 5.
    pub reward: f32,
    /// |x(t) − w_{r'}(t)|.
    pub quantization_error: f32,
    /// Neurons in the sensory map after this step (a growing map's size over time).
    pub map_size: u32,
}
