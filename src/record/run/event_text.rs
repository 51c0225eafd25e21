//! The text line of each run event in the recording's `events` log.

use crate::sim::observe::RunEvent;
use rerun::components::TextLogLevel;

/// (time, text, level) of `event`; `name` names robot i, `success_radius`
/// is the target's (m).
pub(super) fn describe(
    event: &RunEvent,
    name: impl Fn(usize) -> String,
    success_radius: f64,
) -> (f64, String, &'static str) {
    match event {
        RunEvent::EnteredSuccessRadius { robot, time_s } => (
            *time_s,
            format!(
                "{} entered the success radius ({:.2} m) at t = {:.2} s",
                name(*robot),
                success_radius,
                time_s
            ),
            TextLogLevel::INFO,
        ),
        RunEvent::LeftSuccessRadius { robot, time_s } => (
            *time_s,
            format!(
                "{} left the success radius at t = {time_s:.2} s",
                name(*robot)
            ),
            TextLogLevel::WARN,
        ),
        RunEvent::Stuck { robot, time_s } => (
            *time_s,
            format!(
                "{} is stuck at t = {time_s:.2} s: held by the slide filter or the avoidance within {} m of one spot for {} s",
                name(*robot),
                crate::sim::events::STUCK_RADIUS_M,
                crate::sim::events::STUCK_AFTER_S
            ),
            TextLogLevel::WARN,
        ),
        RunEvent::Unstuck { robot, time_s } => (
            *time_s,
            format!("{} got free at t = {time_s:.2} s", name(*robot)),
            TextLogLevel::INFO,
        ),
        RunEvent::ObstacleContact {
            robot,
            obstacle,
            time_s,
        } => (
            *time_s,
            format!(
                "{} touched obstacle `{obstacle}` at t = {time_s:.2} s",
                name(*robot)
            ),
            TextLogLevel::WARN,
        ),
        RunEvent::RobotContact {
            robot,
            other,
            time_s,
        } => (
            *time_s,
            format!(
                "{} and {} touched at t = {time_s:.2} s",
                name(*robot),
                name(*other)
            ),
            TextLogLevel::WARN,
        ),
        RunEvent::KinematicInsideObstacle {
            robot,
            obstacle,
            time_s,
        } => (
            *time_s,
            format!(
                "{}'s kinematic unicycle drove into obstacle `{obstacle}` at t = {time_s:.2} s (the ideal model has no contacts)",
                name(*robot)
            ),
            TextLogLevel::DEBUG,
        ),
        RunEvent::SlideFilterEngaged { robot, time_s } => (
            *time_s,
            format!(
                "{} met an obstacle's footprint at t = {time_s:.2} s: the slide filter turns it along",
                name(*robot)
            ),
            TextLogLevel::DEBUG,
        ),
        RunEvent::BoundaryFollowStarted { robot, time_s } => (
            *time_s,
            format!(
                "{} follows an obstacle's boundary from t = {time_s:.2} s: the target is behind it",
                name(*robot)
            ),
            TextLogLevel::INFO,
        ),
        RunEvent::BoundaryFollowEnded { robot, time_s } => (
            *time_s,
            format!(
                "{} left the boundary at t = {time_s:.2} s, nearer the target",
                name(*robot)
            ),
            TextLogLevel::INFO,
        ),
        RunEvent::ScheduleReentered {
            robot,
            time_s,
            distance_m,
            clock_s,
        } => (
            *time_s,
            format!(
                "{} is {distance_m:.2} m out at t = {time_s:.2} s, behind the policy's schedule \
                 after the avoidance delayed it: its clock is set back to {clock_s:.2} s",
                name(*robot)
            ),
            TextLogLevel::INFO,
        ),
        RunEvent::TippedOver { robot, time_s } => (
            *time_s,
            format!("{} tipped over at t = {time_s:.2} s", name(*robot)),
            TextLogLevel::ERROR,
        ),
    }
}
