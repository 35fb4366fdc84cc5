//! Foot placement: planted intervals and swing arcs for each foot, and a footstep planner
//! that walks a body along a path. Planted feet do not move; swing arcs lift before they
//! travel and land with zero horizontal speed.

use motion::quat::Vec3;

use super::rig::{Body, FootSpec};

/// One interval during which a foot is planted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// Start time (s).
    pub start: f32,
    /// End time (s).
    pub end: f32,
    /// Ankle position.
    pub ankle: Vec3,
    /// Foot yaw (rad).
    pub yaw: f32,
}

/// The plants of one foot in time order, with the swing arcs between them.
#[derive(Debug, Clone, PartialEq)]
pub struct FootTrack {
    /// Planted intervals, in time order, not overlapping.
    pub plants: Vec<Plant>,
    /// Peak swing height (m) above the straight line between two plants.
    pub lift: f32,
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Interpolates angles along the shorter arc.
pub fn lerp_angle(a: f32, b: f32, s: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let d = (b - a + std::f32::consts::PI).rem_euclid(tau) - std::f32::consts::PI;
    a + d * s
}

impl FootTrack {
    /// The foot's target at time `t` (s).
    pub fn at(&self, t: f32) -> FootSpec {
        let first = self.plants[0];
        if t <= first.end {
            return FootSpec {
                ankle: first.ankle,
                yaw: first.yaw,
                pitch: 0.0,
                planted: true,
            };
        }
        for pair in self.plants.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if t >= b.start && t <= b.end {
                return FootSpec {
                    ankle: b.ankle,
                    yaw: b.yaw,
                    pitch: 0.0,
                    planted: true,
                };
            }
            if t > a.end && t < b.start {
                let s = (t - a.end) / (b.start - a.end);
                // lift first, travel in the middle 80 %, set down last
                let h = smoothstep((s - 0.1) / 0.8);
                let arc = (std::f32::consts::PI * s).sin();
                let ankle = [
                    a.ankle[0] + (b.ankle[0] - a.ankle[0]) * h,
                    a.ankle[1] + (b.ankle[1] - a.ankle[1]) * s + self.lift * arc,
                    a.ankle[2] + (b.ankle[2] - a.ankle[2]) * h,
                ];
                return FootSpec {
                    ankle,
                    yaw: lerp_angle(a.yaw, b.yaw, h),
                    pitch: 0.25 * arc,
                    planted: false,
                };
            }
        }
        let last = self.plants[self.plants.len() - 1];
        FootSpec {
            ankle: last.ankle,
            yaw: last.yaw,
            pitch: 0.0,
            planted: true,
        }
    }
}

/// Timing and placement of a stepping gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Duration of one cycle (two steps), s.
    pub cycle: f32,
    /// Fraction of the cycle each foot is planted (walk ≈ 0.6, run < 0.5).
    pub duty: f32,
    /// Swing height (m).
    pub lift: f32,
    /// Half the lateral distance between the feet (m).
    pub width: f32,
}

/// Half the lateral distance between the feet when standing still.
pub const STANCE_WIDTH: f32 = 0.1;

/// Where a foot stands beside a body at `xz` facing `heading`.
pub fn stance_position(body: &Body, xz: [f32; 2], heading: f32, side: usize, width: f32) -> Vec3 {
    let lateral = if side == 0 { width } else { -width };
    [
        xz[0] + lateral * heading.cos(),
        body.ankle_height(side),
        xz[1] - lateral * heading.sin(),
    ]
}

/// Plans footsteps for a body moving along `path(t) → (xz, heading)` during `[0, move_time]`
/// and standing still afterwards: each step lands where the body will be at the middle of
/// that foot's stance, `gait.width` to its side; the first and last plants are the standing
/// stance ([`STANCE_WIDTH`]), so clips chain. `lead` (0 left, 1 right) lifts first.
pub fn plan_steps(
    body: &Body,
    path: &dyn Fn(f32) -> ([f32; 2], f32),
    move_time: f32,
    gait: Gait,
    lead: usize,
) -> [FootTrack; 2] {
    std::array::from_fn(|side| {
        let (xz0, h0) = path(0.0);
        let mut lift_off = 0.05 + if side == lead { 0.0 } else { 0.5 * gait.cycle };
        let first = stance_position(body, xz0, h0, side, STANCE_WIDTH);
        let mut plants = vec![Plant {
            start: f32::NEG_INFINITY,
            end: lift_off,
            ankle: first,
            yaw: h0,
        }];
        loop {
            let land = lift_off + (1.0 - gait.duty) * gait.cycle;
            let mid = land + 0.5 * gait.duty * gait.cycle;
            if mid >= move_time {
                let (xz, h) = path(move_time);
                let ankle = stance_position(body, xz, h, side, STANCE_WIDTH);
                plants.push(Plant {
                    start: land,
                    end: f32::INFINITY,
                    ankle,
                    yaw: h,
                });
                break;
            }
            let (xz, h) = path(mid);
            let end = land + gait.duty * gait.cycle;
            plants.push(Plant {
                start: land,
                end,
                ankle: stance_position(body, xz, h, side, gait.width),
                yaw: h,
            });
            lift_off = end;
        }
        FootTrack {
            plants,
            lift: gait.lift,
        }
    })
}
