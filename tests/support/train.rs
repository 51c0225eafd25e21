//! Shared by the training tests: a small, fast training config.

/// The notebook set-up shrunk to run in about a second: M = 200, a 32-16
/// network, 40 epochs, control bounds of 3.
pub const SHORT: &str = r#"
name = "short"
seed = 5
system = "unicycle"
[domain]
low = [-3.0, -3.0, -3.0]
high = [3.0, 3.0, 3.0]
[target]
mean = [0.0, 0.0, 0.0]
std = [0.3, 0.3, 0.3]
[forward]
samples = 200
sigma = 1.0
horizon_s = 5.0
dt_s = 0.05
[cost]
instances = 10
bandwidth = 0.3
[policy]
hidden = [32, 16]
control_bounds = [3.0, 3.0]
[optim]
epochs = 40
learning_rate = 0.01
"#;
