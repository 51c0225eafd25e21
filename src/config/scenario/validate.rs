//! Range and consistency checks of a scenario: every failure names its field.

use super::*;
use crate::config::RateFit;
use crate::geom::MAX_ABS_ANGLE_RAD;

/// Why [`MAX_ABS_ANGLE_RAD`] bounds an angle, for its messages.
const ANGLE_WHY: &str = "a heading the f32 physics holds";

/// The largest friction coefficient (real ones are below about 2).
const MAX_FRICTION: f64 = 1e3;
const FRICTION_WHY: &str = "real friction coefficients are below about 2";

/// The largest damping (1/s): at 1e3 /s a robot's speed decays within a
/// millisecond; at 1e30 the robots froze silently.
const MAX_DAMPING_PER_S: f64 = 1e3;
const DAMPING_WHY: &str = "damping of 1e3 /s stops a robot within a millisecond";

/// The largest wheel-motor torque limit, N·m (`robot.motor_max_torque_nm`).
const MAX_MOTOR_TORQUE_NM: f64 = 1e6;

/// The largest velocity-motor stiffness (`robot.motor_factor`).
const MAX_MOTOR_FACTOR: f64 = 1e12;

/// The largest `policy.position_scale` and `time_scale`, and the inverse of
/// the smallest: at a time scale of 1e-308 the policy commanded 0 m/s.
const MAX_POLICY_SCALE: f64 = 1e3;

/// The smallest `robot.mass_scale`: at 1e-30 the robots froze silently.
const MIN_MASS_SCALE: f64 = 1e-3;

/// Why [`MAX_WORLD_M`] bounds positions and sizes, for its messages.
const WORLD_WHY: &str = "the f32 physics resolves 8 mm at 1e5 m";

/// Every element of `values` (a position or size, m) within [`MAX_WORLD_M`].
fn in_world(v: &Validator<'_>, field: &str, values: &[f64]) -> Result<()> {
    for (k, x) in values.iter().enumerate() {
        v.bounded(&format!("{field}[{k}]"), *x, MAX_WORLD_M, WORLD_WHY)?;
    }
    Ok(())
}

/// Longest scenario name or report file name (bytes): with the extensions
/// and the temporary names' suffixes added, a file name must stay within
/// the 255 bytes of common file systems (a 300-byte name failed only after
/// the whole run, when the recording was renamed).
pub const MAX_NAME_BYTES: usize = 200;

/// A name that can be a file name on its own: not empty, `.` or `..`, at
/// most [`MAX_NAME_BYTES`], no path separator or control character (a NUL
/// is refused by the OS; a newline made `a⏎b.rrd`).
fn file_name_ok(n: &str) -> bool {
    !n.is_empty()
        && n.len() <= MAX_NAME_BYTES
        && n != "."
        && n != ".."
        && !n.chars().any(|c| c == '/' || c == '\\' || c.is_control())
}

/// The first 40 characters of `s`, for a message.
fn shorten(s: &str) -> String {
    match s.char_indices().nth(40) {
        Some((k, _)) => format!("{}…", &s[..k]),
        None => s.to_string(),
    }
}

impl ScenarioFile {
    /// Range and consistency checks. Returns (physics steps per control tick,
    /// number of ticks).
    pub fn validate(&self, path: &Path) -> Result<(usize, u64)> {
        let v = Validator::new(path);
        if let Some(n) = &self.name {
            if !file_name_ok(n) {
                return Err(v.fail(
                    "name",
                    format!(
                        "a non-empty name of at most {MAX_NAME_BYTES} bytes without path \
                         separators or control characters, not `.` or `..` (it names the \
                         output files), found {:?}",
                        shorten(n)
                    ),
                ));
            }
        }
        v.positive("duration_s", self.duration_s)?;
        v.positive("control_rate_hz", self.control_rate_hz)?;

        // [world]
        let w = &self.world;
        v.all_finite("world.gravity_mps2", &w.gravity_mps2)?;
        let g = w.gravity_mps2.iter().map(|x| x * x).sum::<f64>().sqrt();
        if g > MAX_GRAVITY_MPS2 {
            return Err(v.fail(
                "world.gravity_mps2",
                format!(
                    "a gravity of at most {MAX_GRAVITY_MPS2} m/s² (about 100 g), found {g:?} m/s²"
                ),
            ));
        }
        if w.gravity_mps2[2] >= 0.0 {
            return Err(v.fail(
                "world.gravity_mps2",
                format!(
                    "gravity pointing down (z < 0; the wheels need it for traction), found {:?}",
                    w.gravity_mps2
                ),
            ));
        }
        v.positive("world.timestep_s", w.timestep_s)?;
        if w.timestep_s > 0.05 {
            return Err(v.fail(
                "world.timestep_s",
                format!("a timestep <= 0.05 s, found {}", w.timestep_s),
            ));
        }
        v.in_range("world.substeps", w.substeps, 1, MAX_SUBSTEPS)?;
        v.in_range(
            "world.solver_iterations",
            w.solver_iterations,
            1,
            MAX_SOLVER_ITERATIONS,
        )?;
        v.within(
            "world.ground_friction",
            w.ground_friction,
            [0.0, MAX_FRICTION],
            FRICTION_WHY,
        )?;
        v.positive_at_most(
            "world.ground_half_extent_m",
            w.ground_half_extent_m,
            MAX_WORLD_M,
            WORLD_WHY,
        )?;
        let period = 1.0 / self.control_rate_hz;
        let steps = period / w.timestep_s;
        if steps > MAX_STEPS_PER_TICK as f64 + 0.5 {
            // Whole below 1e9, else in exponent form (not 300 digits).
            let shown = if steps < 1e9 {
                format!("{steps:.0}")
            } else {
                format!("{steps:.3e}")
            };
            return Err(v.fail(
                "world.timestep_s",
                format!(
                    "at most {MAX_STEPS_PER_TICK} physics steps per control tick (1 / \
                     control_rate_hz / world.timestep_s = 1 / {:?} Hz / {:?} s), found {shown}",
                    self.control_rate_hz, w.timestep_s
                ),
            ));
        }
        let steps_per_tick = steps.round();
        if steps_per_tick < 1.0 || (steps - steps_per_tick).abs() > 1e-6 * steps.max(1.0) {
            return Err(v.fail(
                "control_rate_hz",
                format!(
                    "a control period (1 / {} Hz) that is a whole number >= 1 of world.timestep_s \
                     ({} s); it is {steps:.4} timesteps",
                    self.control_rate_hz, w.timestep_s
                ),
            ));
        }
        let ticks = (self.duration_s * self.control_rate_hz).round();
        // Not rounded up to one: 0.026 s at 20 Hz simulated 0.05 s.
        if self.duration_s * self.control_rate_hz < 1.0 - 1e-9 {
            return Err(v.fail(
                "duration_s",
                format!(
                    "a duration of at least one control period (1 / control_rate_hz = {:?} s; \
                     a run lasts whole periods, the nearest number of them), found {:?} s",
                    1.0 / self.control_rate_hz,
                    self.duration_s
                ),
            ));
        }
        let total = ticks * steps_per_tick;
        if total > MAX_PHYSICS_STEPS as f64 {
            return Err(v.fail(
                "duration_s",
                format!(
                    "at most {MAX_PHYSICS_STEPS} physics steps in all (duration_s / \
                     world.timestep_s = {:?} s / {:?} s), found {total:.3e}",
                    self.duration_s, w.timestep_s
                ),
            ));
        }

        // [robot]
        let r = &self.robot;
        if r.urdf.as_os_str().is_empty() {
            return Err(v.fail("robot.urdf", "a path to a URDF file"));
        }
        if let Some(names) = &r.wheel_joints {
            v.len("robot.wheel_joints", names.len(), 4)?;
            if let Some(n) = (1..4).find(|&k| names[..k].contains(&names[k])) {
                return Err(v.fail(
                    "robot.wheel_joints",
                    format!("four different joint names, `{}` is given twice", names[n]),
                ));
            }
        }
        v.within(
            "robot.wheel_friction",
            r.wheel_friction,
            [0.0, MAX_FRICTION],
            FRICTION_WHY,
        )?;
        for (field, damping) in [
            ("robot.linear_damping", r.linear_damping),
            ("robot.angular_damping", r.angular_damping),
        ] {
            v.within(field, damping, [0.0, MAX_DAMPING_PER_S], DAMPING_WHY)?;
        }
        v.within(
            "robot.mass_scale",
            r.mass_scale,
            [MIN_MASS_SCALE, MAX_MASS_SCALE],
            "at 1e-30 the robots froze in the f32 physics",
        )?;
        v.positive_at_most(
            "robot.motor_max_torque_nm",
            r.motor_max_torque_nm(),
            MAX_MOTOR_TORQUE_NM,
            "a wheel motor; the Husky's give tens of N·m, and beyond f32 the limit is lost",
        )?;
        v.positive_at_most(
            "robot.motor_factor",
            r.motor_factor(),
            MAX_MOTOR_FACTOR,
            "1e5 already holds the wheel speed within 0.5 %",
        )?;
        if r.wheel_model == Some(WheelModel::Contact) {
            // The contact wheels have no motor: a motor setting would be
            // silently ignored.
            for (field, set) in [
                ("robot.motor_max_torque_nm", r.motor_max_torque_nm),
                ("robot.motor_factor", r.motor_factor),
            ] {
                if let Some(value) = set {
                    return Err(v.fail(
                        field,
                        format!(
                            "no motor setting with robot.wheel_model = \"contact\", whose wheels \
                             have no motor (the drive force is limited by friction only; remove \
                             the field, or set wheel_model = \"joints\" for a motor model), \
                             found {value}"
                        ),
                    ));
                }
            }
        }
        v.positive_at_most(
            "robot.max_speed_mps",
            r.max_speed_mps,
            MAX_SPEED_MPS,
            "a ground robot; the Husky's is 1 m/s",
        )?;
        v.positive_at_most(
            "robot.max_yaw_rate_rps",
            r.max_yaw_rate_rps,
            MAX_YAW_RATE_RPS,
            "a ground robot; the Husky's is 2 rad/s",
        )?;
        v.positive_at_most(
            "robot.effective_track_factor",
            r.effective_track_factor(),
            MAX_TRACK_FACTOR,
            "skid-steer factors are 1 to 3",
        )?;

        // [fleet]
        let f = &self.fleet;
        v.in_range("fleet.count", f.count, 1, MAX_FLEET)?;
        v.non_negative("fleet.min_separation_m", f.min_separation_m)?;
        match (&f.uniform, &f.poses) {
            (Some(_), Some(_)) | (None, None) => {
                return Err(v.fail(
                    "fleet",
                    "exactly one of `fleet.uniform` (a box) or `fleet.poses` (a list)",
                ))
            }
            (Some(b), None) => {
                for (name, range) in [("x_m", b.x_m), ("y_m", b.y_m), ("yaw_rad", b.yaw_rad)] {
                    v.range(&format!("fleet.uniform.{name}"), range)?;
                }
                in_world(&v, "fleet.uniform.x_m", &b.x_m)?;
                in_world(&v, "fleet.uniform.y_m", &b.y_m)?;
                for (k, end) in b.yaw_rad.iter().enumerate() {
                    let field = format!("fleet.uniform.yaw_rad[{k}]");
                    v.bounded(&field, *end, MAX_ABS_ANGLE_RAD, ANGLE_WHY)?;
                }
            }
            (None, Some(poses)) => {
                v.len("fleet.poses", poses.len(), f.count)?;
                for (i, p) in poses.iter().enumerate() {
                    v.all_finite(&format!("fleet.poses[{i}]"), p)?;
                    in_world(&v, &format!("fleet.poses[{i}]"), &p[..2])?;
                    let field = format!("fleet.poses[{i}][2]");
                    v.bounded(&field, p[2], MAX_ABS_ANGLE_RAD, ANGLE_WHY)?;
                    for (k, o) in self.obstacles.iter().enumerate() {
                        let d = footprint_distance(o, p[0], p[1]);
                        if d < INITIAL_OBSTACLE_CLEARANCE_M {
                            return Err(v.fail(
                                &format!("fleet.poses[{i}]"),
                                format!(
                                    "a position at least {INITIAL_OBSTACLE_CLEARANCE_M} m from \
                                     obstacles[{k}], found {d:.3} m"
                                ),
                            ));
                        }
                    }
                }
                for i in 0..poses.len() {
                    for j in 0..i {
                        let d = (poses[i][0] - poses[j][0]).hypot(poses[i][1] - poses[j][1]);
                        if d < f.min_separation_m {
                            return Err(v.fail(
                                &format!("fleet.poses[{i}]"),
                                format!(
                                    "a position at least fleet.min_separation_m = {} m from \
                                     fleet.poses[{j}], found {d:.3} m",
                                    f.min_separation_m
                                ),
                            ));
                        }
                    }
                }
            }
        }

        // [policy]
        for (field, scale) in [
            ("policy.position_scale", self.policy.position_scale),
            ("policy.time_scale", self.policy.time_scale),
        ] {
            v.within(
                field,
                scale,
                [1.0 / MAX_POLICY_SCALE, MAX_POLICY_SCALE],
                "beyond, the policy's commands round to 0 or overflow the robot's limits",
            )?;
        }

        // [safety]
        v.non_negative("safety.inflate_m", self.safety.inflate_m)?;
        v.positive("safety.lookahead_s", self.safety.lookahead_s)?;
        v.positive("safety.turn_time_s", self.safety.turn_time_s)?;
        let safety_default = SafetyConfig::default();
        v.fit_control_rate(
            "safety.turn_time_s",
            RateFit::AtLeastOnePeriod,
            self.safety.slide_filter,
            (self.safety.turn_time_s, safety_default.turn_time_s),
            self.control_rate_hz,
        )?;

        let avoidance_on = self.avoidance.active(!self.obstacles.is_empty());
        self.avoidance
            .validate(&v, self.control_rate_hz, avoidance_on)?;

        // [separation]
        let sep = &self.separation;
        v.non_negative("separation.margin_m", sep.margin_m)?;
        v.positive("separation.rate_hz", sep.rate_hz)?;
        let separation_on = sep.active(w.robot_collisions);
        v.fit_control_rate(
            "separation.rate_hz",
            RateFit::AtMostHalfRate,
            separation_on,
            (sep.rate_hz, SeparationConfig::default().rate_hz),
            self.control_rate_hz,
        )?;

        // [target]
        let t = &self.target;
        v.all_finite("target.mean_m", &t.mean_m)?;
        in_world(&v, "target.mean_m", &t.mean_m)?;
        let c = t.covariance_m2;
        v.all_finite(
            "target.covariance_m2",
            &[c[0][0], c[0][1], c[1][0], c[1][1]],
        )?;
        let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
        if (c[0][1] - c[1][0]).abs() > 1e-12 || c[0][0] <= 0.0 || det <= 0.0 {
            return Err(v.fail(
                "target.covariance_m2",
                "a symmetric positive-definite 2x2 matrix [[sxx, sxy], [sxy, syy]]",
            ));
        }
        // A spread wider than the world is no target (the report's reference
        // distances came out at 1e150 m).
        for (k, var) in [c[0][0], c[1][1]].into_iter().enumerate() {
            if var.sqrt() > MAX_WORLD_M {
                return Err(v.fail(
                    "target.covariance_m2",
                    format!(
                        "variances with a root of at most {MAX_WORLD_M:e} m ({WORLD_WHY}), \
                         found {var:e} on the diagonal's entry {k}"
                    ),
                ));
            }
        }
        v.positive("target.success_radius_m", t.success_radius_m)?;
        v.bounded(
            "target.success_radius_m",
            t.success_radius_m,
            MAX_WORLD_M,
            WORLD_WHY,
        )?;

        // [[obstacles]]
        for (i, o) in self.obstacles.iter().enumerate() {
            validate_obstacle(&v, &format!("obstacles[{i}]"), o)?;
            if let Some(name) = &o.name {
                if self.obstacles[..i]
                    .iter()
                    .any(|p| p.name.as_ref() == Some(name))
                {
                    return Err(v.fail(
                        &format!("obstacles[{i}].name"),
                        format!("a name no other obstacle has, `{name}` is taken"),
                    ));
                }
            }
            if o.footprint().contains(t.mean_m[0], t.mean_m[1]) {
                return Err(v.fail(
                    "target.mean_m",
                    format!("a target mean outside every obstacle, it is inside obstacles[{i}]"),
                ));
            }
        }

        // [output]
        if let Some(dir) = &self.output.dir {
            if dir.as_os_str().is_empty() {
                return Err(v.fail(
                    "output.dir",
                    "a directory name (leave it out for out/<name>)",
                ));
            }
        }
        if let Some(report) = &self.output.report {
            if !file_name_ok(report) {
                return Err(v.fail(
                    "output.report",
                    format!(
                        "a file name inside output.dir of at most {MAX_NAME_BYTES} bytes, \
                         without path separators or control characters, found {:?}",
                        shorten(report)
                    ),
                ));
            }
        }

        Ok((steps_per_tick as usize, ticks as u64))
    }
}

/// Range and shape checks of one `[[obstacles]]` entry, naming `field`.
pub fn validate_obstacle(v: &Validator<'_>, field: &str, o: &ObstacleConfig) -> Result<()> {
    v.all_finite(&format!("{field}.position_m"), &o.position_m)?;
    in_world(v, &format!("{field}.position_m"), &o.position_m)?;
    v.bounded(
        &format!("{field}.yaw_rad"),
        o.yaw_rad,
        MAX_ABS_ANGLE_RAD,
        ANGLE_WHY,
    )?;
    v.within(
        &format!("{field}.friction"),
        o.friction,
        [0.0, MAX_FRICTION],
        FRICTION_WHY,
    )?;
    let need = |name: &str, present: bool| -> Result<()> {
        if present {
            Ok(())
        } else {
            Err(v.fail(
                &format!("{field}.{name}"),
                format!("a value: a {:?} obstacle needs it", o.shape).to_lowercase(),
            ))
        }
    };
    let forbid = |name: &str, present: bool| -> Result<()> {
        if present {
            Err(v.fail(
                &format!("{field}.{name}"),
                format!("no such field on a {:?} obstacle", o.shape).to_lowercase(),
            ))
        } else {
            Ok(())
        }
    };
    let (he, r, hh, pts) = (
        o.half_extents_m.is_some(),
        o.radius_m.is_some(),
        o.half_height_m.is_some(),
        o.points_m.is_some(),
    );
    match o.shape {
        ObstacleShape::Cuboid => {
            need("half_extents_m", he)?;
            forbid("radius_m", r)?;
            forbid("half_height_m", hh)?;
            forbid("points_m", pts)?;
        }
        ObstacleShape::Ball => {
            need("radius_m", r)?;
            forbid("half_extents_m", he)?;
            forbid("half_height_m", hh)?;
            forbid("points_m", pts)?;
        }
        ObstacleShape::Cylinder => {
            need("radius_m", r)?;
            need("half_height_m", hh)?;
            forbid("half_extents_m", he)?;
            forbid("points_m", pts)?;
        }
        ObstacleShape::Prism => {
            need("points_m", pts)?;
            need("half_height_m", hh)?;
            forbid("half_extents_m", he)?;
            forbid("radius_m", r)?;
        }
    }
    if let Some(h) = o.half_extents_m {
        for (k, x) in h.iter().enumerate() {
            let f = format!("{field}.half_extents_m[{k}]");
            v.positive_at_most(&f, *x, MAX_WORLD_M, WORLD_WHY)?;
        }
    }
    if let Some(x) = o.radius_m {
        v.positive_at_most(&format!("{field}.radius_m"), x, MAX_WORLD_M, WORLD_WHY)?;
    }
    if let Some(x) = o.half_height_m {
        v.positive_at_most(&format!("{field}.half_height_m"), x, MAX_WORLD_M, WORLD_WHY)?;
    }
    if let Some(p) = &o.points_m {
        let f = format!("{field}.points_m");
        if p.len() < 3 {
            return Err(v.fail(&f, format!("at least 3 vertices, found {}", p.len())));
        }
        for (k, q) in p.iter().enumerate() {
            v.all_finite(&format!("{f}[{k}]"), q)?;
            in_world(v, &format!("{f}[{k}]"), q)?;
        }
        if !crate::geom::is_strictly_convex(p) {
            return Err(v.fail(
                &f,
                "the vertices of a convex polygon in order (no three collinear, no crossing)",
            ));
        }
    }
    Ok(())
}
