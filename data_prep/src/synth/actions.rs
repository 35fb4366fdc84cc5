//! The action library: each action turns a random parameter draw into per-frame
//! [`FrameSpec`]s, starting from a standing body and ending in one, so actions chain into
//! composites. Legs come from foot targets (see [`super::feet`]), the rest from joint angles.

use std::f32::consts::{FRAC_PI_2, PI};

use motion::quat::{add, sub};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::feet::{FootTrack, Gait, Plant, STANCE_WIDTH, plan_steps, stance_position};
use super::rig::{ArmPose, Body, FootSpec, FrameSpec, roll};

pub use motion::FPS;

/// Where a segment starts or ends: a standing body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    /// Pelvis xz.
    pub xz: [f32; 2],
    /// Facing (rad).
    pub heading: f32,
}

/// A generated stretch of motion.
#[derive(Debug, Clone)]
pub struct Segment {
    /// One spec per frame.
    pub frames: Vec<FrameSpec>,
    /// The standing state it ends in.
    pub end: Start,
    /// The parameters drawn, for the manifest.
    pub params: Vec<(&'static str, f32)>,
    /// The moment that best shows the action word: the ground-truth keypose.
    pub key: KeyMoment,
}

/// The ground-truth keypose of a segment, in seconds from its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyMoment {
    /// When the keypose happens.
    pub time: f32,
    /// The stretch of the action around it, `[start, end]`.
    pub window: (f32, f32),
}

impl KeyMoment {
    fn new(time: f32, start: f32, end: f32) -> Self {
        Self {
            time,
            window: (start.max(0.0), end),
        }
    }

    /// The key frame and the window `[start, end)` in frames, clamped to `frames` frames.
    pub fn frames(&self, frames: usize) -> (usize, (usize, usize)) {
        let last = frames.saturating_sub(1);
        let f = |t: f32| ((t * FPS).round().max(0.0) as usize).min(last);
        let (a, b) = (f(self.window.0), f(self.window.1) + 1);
        (f(self.time).clamp(a, b - 1), (a, b))
    }
}

fn forward(h: f32) -> [f32; 2] {
    [h.sin(), h.cos()]
}

fn left_of(h: f32) -> [f32; 2] {
    [h.cos(), -h.sin()]
}

fn offset(xz: [f32; 2], dir: [f32; 2], d: f32) -> [f32; 2] {
    [xz[0] + dir[0] * d, xz[1] + dir[1] * d]
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// 0 → 1 → 0 over `[a, b]`, smooth, holding 1 between `a + ramp` and `b − ramp`.
fn envelope(t: f32, a: f32, b: f32, ramp: f32) -> f32 {
    smoothstep((t - a) / ramp) * smoothstep((b - t) / ramp)
}

/// Distance covered at time `t` by a move of `total` seconds at top speed `v`, with linear
/// speed ramps of `ramp` seconds at both ends.
fn ramped_distance(t: f32, total: f32, v: f32, ramp: f32) -> f32 {
    let t = t.clamp(0.0, total);
    let r = ramp.min(0.5 * total);
    let d = if t < r {
        t * t / (2.0 * r)
    } else if t < total - r {
        0.5 * r + (t - r)
    } else {
        total - r - (total - t).powi(2) / (2.0 * r)
    };
    v * d
}

fn frames_for(seconds: f32) -> usize {
    (seconds * FPS).round() as usize
}

/// A standing spec at `start`, both feet planted.
fn standing(body: &Body, start: Start) -> FrameSpec {
    FrameSpec {
        pelvis: [start.xz[0], body.standing_height(), start.xz[1]],
        heading: start.heading,
        torso: [0.0; 3],
        nod: 0.0,
        arms: [ArmPose::REST; 2],
        feet: [0, 1].map(|side| FootSpec {
            ankle: stance_position(body, start.xz, start.heading, side, STANCE_WIDTH),
            yaw: start.heading,
            pitch: 0.0,
            planted: true,
        }),
    }
}

/// One spec per frame for `total` seconds: `base`, changed by `f(t, spec)` at each time `t`.
fn over_time(base: FrameSpec, total: f32, f: impl Fn(f32, &mut FrameSpec)) -> Vec<FrameSpec> {
    (0..frames_for(total))
        .map(|i| {
            let mut spec = base;
            f(i as f32 / FPS, &mut spec);
            spec
        })
        .collect()
}

/// Arms swinging against the legs: each arm moves opposite to its own foot's forward offset.
fn swing_arms(spec: &mut FrameSpec, amount: f32) {
    let fwd = forward(spec.heading);
    let reach = |side: usize| {
        let d = sub(spec.feet[side].ankle, spec.pelvis);
        d[0] * fwd[0] + d[2] * fwd[1]
    };
    for side in 0..2 {
        let raise = (amount * 2.0 * reach(side)).clamp(-0.7, 0.7);
        spec.arms[side] = ArmPose::new(side, raise, 0.08, 0.25 + 0.2 * raise.abs());
    }
}

/// How the upper body rides the steps of a locomotion.
#[derive(Debug, Clone, Copy)]
struct Carriage {
    /// Pelvis drop while moving, metres.
    dip: f32,
    /// Arm swing amplitude.
    arm_swing: f32,
    /// Forward torso lean while moving, radians.
    lean: f32,
}

/// Walking, running, turning and side-stepping: a body carried along `path` by planned steps.
fn locomotion(
    body: &Body,
    path: &dyn Fn(f32) -> ([f32; 2], f32),
    move_time: f32,
    total: f32,
    gait: Gait,
    lead: usize,
    carriage: Carriage,
) -> Vec<FrameSpec> {
    let Carriage {
        dip,
        arm_swing,
        lean,
    } = carriage;
    let tracks = plan_steps(body, path, move_time, gait, lead);
    (0..frames_for(total))
        .map(|i| {
            let t = i as f32 / FPS;
            let (xz, heading) = path(t.min(move_time));
            let moving = envelope(t, 0.0, move_time + 0.3, 0.4);
            let mut spec = FrameSpec {
                pelvis: [xz[0], body.standing_height() - dip * moving, xz[1]],
                heading,
                torso: [lean * moving, 0.0, 0.0],
                nod: 0.0,
                arms: [ArmPose::REST; 2],
                feet: [tracks[0].at(t), tracks[1].at(t)],
            };
            swing_arms(&mut spec, arm_swing * moving);
            spec
        })
        .collect()
}

/// The kinds of clip the generator makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Action {
    /// Walk forward.
    Walk,
    /// Walk backward.
    WalkBackward,
    /// Walk in a circle.
    WalkCircle,
    /// Run forward.
    Run,
    /// Jump in place or forward.
    Jump,
    /// Kick with one leg.
    Kick,
    /// Punch with one arm.
    Punch,
    /// Wave one hand.
    Wave,
    /// Bow.
    Bow,
    /// Squat down and up.
    Squat,
    /// Raise both arms.
    RaiseArms,
    /// Throw overarm.
    Throw,
    /// Kneel on one knee and get up.
    Kneel,
    /// Turn around on the spot.
    Turn,
    /// Step sideways.
    Sidestep,
    /// Sit down (onto an unseen seat).
    SitDown,
    /// Stand up from sitting.
    StandUp,
    /// Composite: walk, then jump.
    WalkThenJump,
    /// Composite: walk, then turn around.
    WalkThenTurn,
}

/// Every action, in manifest order.
pub const ACTIONS: [Action; 19] = [
    Action::Walk,
    Action::WalkBackward,
    Action::WalkCircle,
    Action::Run,
    Action::Jump,
    Action::Kick,
    Action::Punch,
    Action::Wave,
    Action::Bow,
    Action::Squat,
    Action::RaiseArms,
    Action::Throw,
    Action::Kneel,
    Action::Turn,
    Action::Sidestep,
    Action::SitDown,
    Action::StandUp,
    Action::WalkThenJump,
    Action::WalkThenTurn,
];

impl Action {
    /// Manifest name.
    pub fn name(self) -> &'static str {
        match self {
            Action::Walk => "walk",
            Action::WalkBackward => "walk_backward",
            Action::WalkCircle => "walk_circle",
            Action::Run => "run",
            Action::Jump => "jump",
            Action::Kick => "kick",
            Action::Punch => "punch",
            Action::Wave => "wave",
            Action::Bow => "bow",
            Action::Squat => "squat",
            Action::RaiseArms => "raise_arms",
            Action::Throw => "throw",
            Action::Kneel => "kneel",
            Action::Turn => "turn",
            Action::Sidestep => "sidestep",
            Action::SitDown => "sit_down",
            Action::StandUp => "stand_up",
            Action::WalkThenJump => "walk_then_jump",
            Action::WalkThenTurn => "walk_then_turn",
        }
    }

    /// The action word: the lemma captions tag as the (first) `VERB`.
    pub fn word(self) -> &'static str {
        match self {
            Action::Walk
            | Action::WalkBackward
            | Action::WalkCircle
            | Action::WalkThenJump
            | Action::WalkThenTurn => "walk",
            Action::Run => "run",
            Action::Jump => "jump",
            Action::Kick => "kick",
            Action::Punch => "punch",
            Action::Wave => "wave",
            Action::Bow => "bow",
            Action::Squat => "squat",
            Action::RaiseArms => "raise",
            Action::Throw => "throw",
            Action::Kneel => "kneel",
            Action::Turn => "turn",
            Action::Sidestep => "sidestep",
            Action::SitDown => "sit",
            Action::StandUp => "stand",
        }
    }

    /// Whether the action is done with one side of the body (then a side is drawn).
    pub fn sided(self) -> bool {
        matches!(
            self,
            Action::Kick
                | Action::Punch
                | Action::Wave
                | Action::Sidestep
                | Action::Kneel
                | Action::Throw
        )
    }

    /// Generates the action from `start`; `side` is 0 (left) or 1 (right).
    pub fn generate(self, body: &Body, rng: &mut ChaCha8Rng, start: Start, side: usize) -> Segment {
        match self {
            Action::Walk => walk(body, rng, start, 1.0),
            Action::WalkBackward => walk(body, rng, start, -1.0),
            Action::WalkCircle => walk_circle(body, rng, start),
            Action::Run => run(body, rng, start),
            Action::Jump => jump(body, rng, start),
            Action::Kick => kick(body, rng, start, side),
            Action::Punch => punch(body, rng, start, side),
            Action::Wave => wave(body, rng, start, side),
            Action::Bow => bow(body, rng, start),
            Action::Squat => squat(body, rng, start),
            Action::RaiseArms => raise_arms(body, rng, start),
            Action::Throw => throw(body, rng, start, side),
            Action::Kneel => kneel(body, rng, start, side),
            Action::Turn => turn(body, rng, start),
            Action::Sidestep => sidestep(body, rng, start, side),
            Action::SitDown => sit(body, rng, start, true),
            Action::StandUp => sit(body, rng, start, false),
            Action::WalkThenJump => chain(walk(body, rng, start, 1.0), |s| jump(body, rng, s)),
            Action::WalkThenTurn => chain(walk(body, rng, start, 1.0), |s| turn(body, rng, s)),
        }
    }
}

impl Action {
    /// For a composite, the frame its second action starts on when generated from `rng` in
    /// this state (the first action's length); `None` for a single action.
    pub fn second_action_frame(
        self,
        body: &Body,
        rng: &mut ChaCha8Rng,
        start: Start,
    ) -> Option<usize> {
        match self {
            Action::WalkThenJump | Action::WalkThenTurn => {
                Some(walk(body, rng, start, 1.0).frames.len())
            }
            _ => None,
        }
    }
}

fn chain(first: Segment, next: impl FnOnce(Start) -> Segment) -> Segment {
    let second = next(first.end);
    let mut frames = first.frames;
    frames.extend(second.frames);
    let mut params = first.params;
    params.extend(second.params);
    // captions name the first action first, so its keypose is the action word's
    Segment {
        frames,
        end: second.end,
        params,
        key: first.key,
    }
}

fn walk(body: &Body, rng: &mut ChaCha8Rng, start: Start, direction: f32) -> Segment {
    let speed = if direction > 0.0 {
        rng.random_range(0.9..1.5)
    } else {
        rng.random_range(0.5..0.9)
    };
    let cycle = rng.random_range(1.0..1.2);
    let move_time = rng.random_range(1.8..3.8);
    let fwd = forward(start.heading);
    let path = move |t: f32| {
        (
            offset(
                start.xz,
                fwd,
                direction * ramped_distance(t, move_time, speed, 0.6),
            ),
            start.heading,
        )
    };
    let gait = Gait {
        cycle,
        duty: 0.62,
        lift: 0.1,
        width: 0.09,
    };
    let lead = rng.random_range(0..2);
    let frames = locomotion(
        body,
        &path,
        move_time,
        move_time + 0.8,
        gait,
        lead,
        Carriage {
            dip: 0.02,
            arm_swing: 0.5,
            lean: 0.05 * direction,
        },
    );
    let end = Start {
        xz: path(move_time).0,
        heading: start.heading,
    };
    Segment {
        frames,
        end,
        params: vec![
            ("speed", speed),
            ("cycle", cycle),
            ("move_time", move_time),
            ("direction", direction),
        ],
        key: KeyMoment::new(0.5 * move_time, 0.0, move_time),
    }
}

fn walk_circle(body: &Body, rng: &mut ChaCha8Rng, start: Start) -> Segment {
    let radius = rng.random_range(1.2..2.5);
    let speed = rng.random_range(0.8..1.3);
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let move_time = rng.random_range(3.5..6.5);
    let left = left_of(start.heading);
    let center = offset(start.xz, left, sign * radius);
    let path = move |t: f32| {
        let angle = sign * ramped_distance(t, move_time, speed, 0.6) / radius;
        let h = start.heading + angle;
        let l = left_of(h);
        (offset(center, l, -sign * radius), h)
    };
    let gait = Gait {
        cycle: 1.1,
        duty: 0.62,
        lift: 0.1,
        width: 0.09,
    };
    let frames = locomotion(
        body,
        &path,
        move_time,
        move_time + 0.8,
        gait,
        rng.random_range(0..2),
        Carriage {
            dip: 0.02,
            arm_swing: 0.45,
            lean: 0.05,
        },
    );
    let end = {
        let (xz, heading) = path(move_time);
        Start { xz, heading }
    };
    Segment {
        frames,
        end,
        params: vec![
            ("radius", radius),
            ("speed", speed),
            ("turn_sign", sign),
            ("move_time", move_time),
        ],
        key: KeyMoment::new(0.5 * move_time, 0.0, move_time),
    }
}

fn run(body: &Body, rng: &mut ChaCha8Rng, start: Start) -> Segment {
    let speed = rng.random_range(2.4..3.2);
    let cycle = rng.random_range(0.66..0.76);
    let move_time = rng.random_range(2.0..4.5);
    let fwd = forward(start.heading);
    let path = move |t: f32| {
        (
            offset(start.xz, fwd, ramped_distance(t, move_time, speed, 0.8)),
            start.heading,
        )
    };
    let gait = Gait {
        cycle,
        duty: 0.4,
        lift: 0.2,
        width: 0.06,
    };
    let frames = locomotion(
        body,
        &path,
        move_time,
        move_time + 1.0,
        gait,
        rng.random_range(0..2),
        Carriage {
            dip: 0.06,
            arm_swing: 0.9,
            lean: 0.2,
        },
    );
    let end = Start {
        xz: path(move_time).0,
        heading: start.heading,
    };
    Segment {
        frames,
        end,
        params: vec![("speed", speed), ("cycle", cycle), ("move_time", move_time)],
        key: KeyMoment::new(0.5 * move_time, 0.0, move_time),
    }
}

fn jump(body: &Body, rng: &mut ChaCha8Rng, start: Start) -> Segment {
    let distance = if rng.random_bool(0.5) {
        rng.random_range(0.3..0.9)
    } else {
        0.0
    };
    let flight = rng.random_range(0.38..0.5);
    let crouch = rng.random_range(0.18..0.28);
    let (t_off, pause) = (rng.random_range(0.7..1.0), rng.random_range(1.0..1.4));
    let t_land = t_off + flight;
    let total = t_land + pause;
    let fwd = forward(start.heading);
    let end = Start {
        xz: offset(start.xz, fwd, distance),
        heading: start.heading,
    };
    let base = standing(body, start);
    let height = 9.81 * flight * flight / 8.0;
    let tracks: [FootTrack; 2] = std::array::from_fn(|side| FootTrack {
        plants: vec![
            Plant {
                start: f32::NEG_INFINITY,
                end: t_off,
                ankle: base.feet[side].ankle,
                yaw: start.heading,
            },
            Plant {
                start: t_land,
                end: f32::INFINITY,
                ankle: stance_position(body, end.xz, end.heading, side, STANCE_WIDTH),
                yaw: start.heading,
            },
        ],
        lift: height,
    });
    let frames = over_time(base, total, |t, spec| {
        // crouch before take-off and after landing
        let down = crouch
            * (envelope(t, t_off - 0.55, t_off + 0.05, 0.3)
                + envelope(t, t_land - 0.05, t_land + 0.6, 0.25));
        let s = ((t - t_off) / flight).clamp(0.0, 1.0);
        let xz = offset(start.xz, fwd, distance * s);
        spec.pelvis = [
            xz[0],
            body.standing_height() - down + 4.0 * height * s * (1.0 - s),
            xz[1],
        ];
        spec.feet = [tracks[0].at(t), tracks[1].at(t)];
        spec.torso = [1.2 * down, 0.0, 0.0];
        let swing = -2.0 * envelope(t, t_off - 0.2, t_land + 0.1, 0.3) + 1.5 * down;
        spec.arms = [0, 1].map(|side| ArmPose::new(side, swing, 0.15, 0.3));
    });
    Segment {
        frames,
        end,
        params: vec![
            ("distance", distance),
            ("flight", flight),
            ("crouch", crouch),
        ],
        key: KeyMoment::new(t_off + 0.5 * flight, t_off - 0.55, t_land + 0.6),
    }
}

fn kick(body: &Body, rng: &mut ChaCha8Rng, start: Start, side: usize) -> Segment {
    let reach = rng.random_range(0.4..0.6);
    let height = rng.random_range(0.25..0.55);
    let (t0, dur) = (rng.random_range(0.5..1.0), rng.random_range(0.7..1.0));
    let total = t0 + dur + rng.random_range(0.8..1.5);
    let base = standing(body, start);
    let fwd = forward(start.heading);
    let toward_stance = left_of(start.heading).map(|c| c * if side == 0 { -0.06 } else { 0.06 });
    let frames = over_time(base, total, |t, spec| {
        let s = ((t - t0) / dur).clamp(0.0, 1.0);
        let shift = envelope(t, t0 - 0.4, t0 + dur + 0.3, 0.35);
        spec.pelvis[0] += toward_stance[0] * shift;
        spec.pelvis[2] += toward_stance[1] * shift;
        let bump = (PI * s).sin().powi(2);
        let foot = &mut spec.feet[side];
        if s > 0.0 && s < 1.0 {
            foot.ankle = add(
                foot.ankle,
                [
                    fwd[0] * reach * bump,
                    height * bump + 0.05 * (PI * s).sin(),
                    fwd[1] * reach * bump,
                ],
            );
            foot.pitch = -0.6 * bump;
            foot.planted = false;
        }
        spec.torso = [-0.25 * bump, 0.0, 0.0];
        spec.arms = [0, 1].map(|a| ArmPose::new(a, -0.3 * bump, 0.35 * shift, 0.4));
    });
    Segment {
        frames,
        end: start,
        params: vec![("reach", reach), ("height", height), ("duration", dur)],
        key: KeyMoment::new(t0 + 0.5 * dur, t0, t0 + dur),
    }
}

/// Fists up in front of the face.
fn guard(side: usize) -> ArmPose {
    ArmPose::new(side, -0.55, 0.25, 2.0)
}

fn punch(body: &Body, rng: &mut ChaCha8Rng, start: Start, side: usize) -> Segment {
    let count = rng.random_range(1..4);
    let interval = rng.random_range(0.55..0.8);
    let t0 = rng.random_range(0.6..1.0);
    let total = t0 + count as f32 * interval + rng.random_range(0.9..1.4);
    let base = standing(body, start);
    let twist_sign = if side == 0 { -1.0 } else { 1.0 };
    let frames = over_time(base, total, |t, spec| {
        let up = envelope(t, 0.1, total - 0.1, 0.45);
        // extension of the k-th punch: fast out (0.15 s), slower back (0.25 s)
        let ext = (0..count)
            .map(|k| {
                let u = t - (t0 + k as f32 * interval);
                if (0.0..0.15).contains(&u) {
                    smoothstep(u / 0.15)
                } else if (0.15..0.4).contains(&u) {
                    1.0 - smoothstep((u - 0.15) / 0.25)
                } else {
                    0.0
                }
            })
            .fold(0.0f32, f32::max);
        for a in 0..2 {
            let pose = if a == side {
                ArmPose::new(a, -0.55 - 0.95 * ext, 0.25 - 0.15 * ext, 2.0 - 1.9 * ext)
            } else {
                guard(a)
            };
            spec.arms[a] = blend_arm(ArmPose::REST, pose, up);
        }
        spec.torso = [0.05 * up, twist_sign * 0.35 * ext, 0.0];
    });
    Segment {
        frames,
        end: start,
        params: vec![("punches", count as f32), ("interval", interval)],
        key: KeyMoment::new(t0 + 0.15, t0, t0 + count as f32 * interval),
    }
}

/// Interpolates two arm poses by `s` (0 → `a`, 1 → `b`).
fn blend_arm(a: ArmPose, b: ArmPose, s: f32) -> ArmPose {
    let mix = |p: [f32; 4], q: [f32; 4]| {
        let sign = if p.iter().zip(&q).map(|(x, y)| x * y).sum::<f32>() < 0.0 {
            -1.0
        } else {
            1.0
        };
        motion::quat::qnormalize(std::array::from_fn(|k| p[k] * (1.0 - s) + sign * q[k] * s))
    };
    ArmPose {
        shoulder: mix(a.shoulder, b.shoulder),
        elbow: mix(a.elbow, b.elbow),
    }
}

fn wave(body: &Body, rng: &mut ChaCha8Rng, start: Start, side: usize) -> Segment {
    let hz = rng.random_range(1.5..2.5);
    let amplitude = rng.random_range(0.25..0.45);
    let hold = rng.random_range(1.2..3.5);
    let total = hold + 1.4;
    let base = standing(body, start);
    let out = if side == 0 { 1.0 } else { -1.0 };
    let frames = over_time(base, total, |t, spec| {
        let up = envelope(t, 0.2, total - 0.2, 0.5);
        let raised = ArmPose {
            shoulder: ArmPose::new(side, -0.35, 1.65, 0.0).shoulder,
            elbow: roll(out * (1.45 + amplitude * (std::f32::consts::TAU * hz * t).sin())),
        };
        spec.arms[side] = blend_arm(ArmPose::REST, raised, up);
        spec.torso = [0.0, 0.0, -out * 0.05 * up];
    });
    Segment {
        frames,
        end: start,
        params: vec![("hz", hz), ("amplitude", amplitude), ("hold", hold)],
        key: KeyMoment::new(0.5 * total, 0.7, total - 0.7),
    }
}

fn bow(body: &Body, rng: &mut ChaCha8Rng, start: Start) -> Segment {
    let depth = rng.random_range(0.5..1.1);
    let hold = rng.random_range(0.3..1.2);
    let (t0, down) = (rng.random_range(0.4..0.9), rng.random_range(0.7..1.1));
    let total = t0 + 2.0 * down + hold + 0.6;
    let base = standing(body, start);
    let back = forward(start.heading).map(|c| -c);
    let frames = over_time(base, total, |t, spec| {
        let b = smoothstep((t - t0) / down) * smoothstep((t0 + down + hold + down - t) / down);
        let pitch = depth * b;
        spec.torso = [pitch, 0.0, 0.0];
        spec.nod = 0.3 * b;
        spec.pelvis[0] += back[0] * 0.14 * b;
        spec.pelvis[2] += back[1] * 0.14 * b;
        spec.pelvis[1] -= 0.03 * b;
        spec.arms = [0, 1].map(|a| ArmPose::new(a, 0.9 * pitch, 0.05, 0.1));
    });
    Segment {
        frames,
        end: start,
        params: vec![("depth", depth), ("hold", hold), ("down", down)],
        key: KeyMoment::new(t0 + down + 0.5 * hold, t0, t0 + 2.0 * down + hold),
    }
}

fn squat(body: &Body, rng: &mut ChaCha8Rng, start: Start) -> Segment {
    let reps = rng.random_range(1..4);
    let bottom = rng.random_range(0.48..0.62);
    let period = rng.random_range(1.5..2.2);
    let t0 = 0.5;
    let total = (t0 + reps as f32 * period + 0.6).min(8.0);
    let base = standing(body, start);
    let back = forward(start.heading).map(|c| -c);
    let frames = over_time(base, total, |t, spec| {
        let u = t - t0;
        let d = if u > 0.0 && u < reps as f32 * period {
            0.5 - 0.5 * (std::f32::consts::TAU * u / period).cos()
        } else {
            0.0
        };
        let drop = (body.standing_height() - bottom) * d;
        spec.pelvis[1] -= drop;
        spec.pelvis[0] += back[0] * 0.18 * d;
        spec.pelvis[2] += back[1] * 0.18 * d;
        spec.torso = [0.6 * d, 0.0, 0.0];
        spec.arms = [0, 1].map(|a| ArmPose::new(a, -1.45 * d, 0.1, 0.1));
    });
    Segment {
        frames,
        end: start,
        params: vec![
            ("reps", reps as f32),
            ("bottom", bottom),
            ("period", period),
        ],
        key: KeyMoment::new(t0 + 0.5 * period, t0, t0 + reps as f32 * period),
    }
}

fn raise_arms(body: &Body, rng: &mut ChaCha8Rng, start: Start) -> Segment {
    let sideways = rng.random_bool(0.5);
    let angle = rng.random_range(2.3..2.9);
    let hold = rng.random_range(0.8..2.5);
    let total = hold + 2.2;
    let base = standing(body, start);
    let frames = over_time(base, total, |t, spec| {
        let up = envelope(t, 0.3, total - 0.3, 0.8) * angle;
        spec.arms = [0, 1].map(|a| {
            if sideways {
                ArmPose::new(a, 0.0, up, 0.1)
            } else {
                ArmPose::new(a, -up, 0.1, 0.1)
            }
        });
        spec.nod = -0.15 * up / angle;
    });
    Segment {
        frames,
        end: start,
        params: vec![
            ("sideways", sideways as u8 as f32),
            ("angle", angle),
            ("hold", hold),
        ],
        key: KeyMoment::new(0.5 * total, 0.3, total - 0.3),
    }
}

fn throw(body: &Body, rng: &mut ChaCha8Rng, start: Start, side: usize) -> Segment {
    let windup = rng.random_range(0.5..0.8);
    let release = rng.random_range(0.3..0.4);
    let t0 = rng.random_range(0.4..0.8);
    let total = t0 + windup + release + 1.4;
    let mut base = standing(body, start);
    // the other foot stands forward
    let fwd = forward(start.heading);
    let other = 1 - side;
    base.feet[other].ankle = add(base.feet[other].ankle, [fwd[0] * 0.2, 0.0, fwd[1] * 0.2]);
    let twist = if side == 1 { 1.0 } else { -1.0 };
    let frames = over_time(base, total, |t, spec| {
        let w = smoothstep((t - t0) / windup);
        let r = smoothstep((t - t0 - windup) / release);
        let back = smoothstep((t - t0 - windup - release - 0.3) / 0.8);
        let (raise, abduct, flex) = (
            0.9 * w - 2.6 * r + 1.7 * back * r,
            1.2 * w - 0.6 * r - 0.6 * back,
            1.7 * w - 1.5 * r - 0.2 * back,
        );
        spec.arms[side] = ArmPose::new(side, raise, abduct.max(0.0), flex.max(0.0));
        spec.arms[other] = ArmPose::new(other, -0.9 * w * (1.0 - back), 0.2, 0.5);
        spec.torso = [
            0.3 * r * (1.0 - back),
            twist * (-0.45 * w + 0.9 * r) * (1.0 - back),
            0.0,
        ];
        spec.pelvis[0] += fwd[0] * 0.1 * (r - back * r);
        spec.pelvis[2] += fwd[1] * 0.1 * (r - back * r);
    });
    Segment {
        frames,
        end: start,
        params: vec![("windup", windup), ("release", release)],
        key: KeyMoment::new(t0 + windup, t0, t0 + windup + release),
    }
}

fn kneel(body: &Body, rng: &mut ChaCha8Rng, start: Start, side: usize) -> Segment {
    let hold = rng.random_range(0.8..2.5);
    let step = rng.random_range(0.4..0.5);
    let (t_step, t_down) = (0.5, 1.4);
    let t_up = t_down + hold;
    let t_back = t_up + 1.0;
    let total = t_back + 0.9;
    let base = standing(body, start);
    let fwd = forward(start.heading);
    let home = base.feet[side].ankle;
    let behind = add(home, [-fwd[0] * step, 0.0, -fwd[1] * step]);
    let track = FootTrack {
        plants: vec![
            Plant {
                start: f32::NEG_INFINITY,
                end: t_step,
                ankle: home,
                yaw: start.heading,
            },
            Plant {
                start: t_step + 0.5,
                end: t_back,
                ankle: behind,
                yaw: start.heading,
            },
            Plant {
                start: t_back + 0.5,
                end: f32::INFINITY,
                ankle: home,
                yaw: start.heading,
            },
        ],
        lift: 0.08,
    };
    let frames = over_time(base, total, |t, spec| {
        spec.feet[side] = track.at(t);
        let k = smoothstep((t - t_step - 0.4) / (t_down - t_step))
            * (1.0 - smoothstep((t - t_up) / 0.8));
        spec.pelvis[1] -= 0.5 * k;
        spec.pelvis[0] -= fwd[0] * 0.12 * k;
        spec.pelvis[2] -= fwd[1] * 0.12 * k;
        spec.torso = [0.15 * k, 0.0, 0.0];
    });
    Segment {
        frames,
        end: start,
        params: vec![("hold", hold), ("step", step)],
        key: KeyMoment::new(0.5 * (t_down + t_up), t_step, t_back),
    }
}

fn turn(body: &Body, rng: &mut ChaCha8Rng, start: Start) -> Segment {
    let angle = rng.random_range(FRAC_PI_2..PI) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let move_time = rng.random_range(1.5..2.8);
    let path = move |t: f32| (start.xz, start.heading + angle * smoothstep(t / move_time));
    let gait = Gait {
        cycle: 0.9,
        duty: 0.62,
        lift: 0.06,
        width: STANCE_WIDTH,
    };
    let lead = if angle > 0.0 { 0 } else { 1 };
    let frames = locomotion(
        body,
        &path,
        move_time,
        move_time + 0.9,
        gait,
        lead,
        Carriage {
            dip: 0.03,
            arm_swing: 0.0,
            lean: 0.0,
        },
    );
    Segment {
        frames,
        end: Start {
            xz: start.xz,
            heading: start.heading + angle,
        },
        params: vec![("angle", angle), ("move_time", move_time)],
        key: KeyMoment::new(0.5 * move_time, 0.0, move_time),
    }
}

fn sidestep(body: &Body, rng: &mut ChaCha8Rng, start: Start, side: usize) -> Segment {
    let distance = rng.random_range(0.6..1.6);
    let speed = rng.random_range(0.45..0.7);
    let move_time = distance / speed + 0.6;
    let dir = left_of(start.heading).map(|c| c * if side == 0 { 1.0 } else { -1.0 });
    let path = move |t: f32| {
        (
            offset(
                start.xz,
                dir,
                ramped_distance(t, move_time, distance / (move_time - 0.6), 0.6),
            ),
            start.heading,
        )
    };
    let gait = Gait {
        cycle: 1.1,
        duty: 0.62,
        lift: 0.07,
        width: 0.12,
    };
    let frames = locomotion(
        body,
        &path,
        move_time,
        move_time + 0.8,
        gait,
        side,
        Carriage {
            dip: 0.04,
            arm_swing: 0.0,
            lean: 0.0,
        },
    );
    Segment {
        frames,
        end: Start {
            xz: path(move_time).0,
            heading: start.heading,
        },
        params: vec![("distance", distance), ("speed", speed)],
        key: KeyMoment::new(0.5 * move_time, 0.0, move_time),
    }
}

fn sit(body: &Body, rng: &mut ChaCha8Rng, start: Start, down: bool) -> Segment {
    let seat = rng.random_range(0.5..0.6);
    let transition = rng.random_range(1.2..1.8);
    let (before, after) = (rng.random_range(0.4..1.2), rng.random_range(0.8..2.0));
    let total = before + transition + after;
    let base = standing(body, start);
    let back = forward(start.heading).map(|c| -c);
    let frames = over_time(base, total, |t, spec| {
        let s = smoothstep((t - before) / transition);
        let k = if down { s } else { 1.0 - s };
        let mid = (PI * s).sin();
        spec.pelvis[1] = body.standing_height() + (seat - body.standing_height()) * k;
        spec.pelvis[0] += back[0] * 0.3 * k;
        spec.pelvis[2] += back[1] * 0.3 * k;
        spec.torso = [0.15 * k + 0.45 * mid, 0.0, 0.0];
        spec.arms = [0, 1].map(|a| ArmPose::new(a, -0.6 * mid - 0.2 * k, 0.1, 0.8 * k + 0.3 * mid));
    });
    Segment {
        frames,
        end: start,
        params: vec![("seat", seat), ("transition", transition)],
        key: KeyMoment::new(
            if down {
                before + transition
            } else {
                before + 0.5 * transition
            },
            before,
            before + transition,
        ),
    }
}
