//! The environment's observation layout, shared by the environment (which writes it) and the
//! controllers' `predict` (which reads it back), so a baseline sees exactly what an agent sees.
//!
//! All entries are float32 in the observation; W = total weight of rider and unicycle (N).
//!
//! Every observation starts with the base entries ([`FIELDS`], [`BASE_SIZE`] of them, the
//! indices below); optional blocks follow in a fixed order, each present when the
//! configuration asks for it ([`Layout`]): the muscle activations when `actuator = "muscle"`,
//! then the rider's height and mass when `observe_body` is set.

use crate::physics::dynamics::NU;
use crate::physics::kinematics::NQ;
use crate::schema::{Dtype, Field};

/// Declares the layout once: an index constant per entry and the table of [`Field`]s.
macro_rules! layout {
    ($( $(#[doc = $doc:literal])* $index:ident = $name:literal [$unit:literal] ),* $(,)?) => {
        layout!(FIELDS; $( $(#[doc = $doc])* $index = $name [$unit] ),*);
    };
    ($table:ident; $( $(#[doc = $doc:literal])* $index:ident = $name:literal [$unit:literal] ),* $(,)?) => {
        #[allow(non_camel_case_types, clippy::upper_case_acronyms, dead_code)]
        enum Entry { $($index),* }
        $( $(#[doc = $doc])* pub const $index: usize = Entry::$index as usize; )*
        /// The entries, in order.
        pub const $table: &[Field] = &[$(
            Field { name: $name, dtype: Dtype::Float32, unit: $unit, doc: concat!($($doc),*) },
        )*];
    };
}

layout! {
    /// sin θw (θw: crank angle of the left pedal; 0 is straight up).
    SIN_THETA_W = "sin_theta_w" ["–"],
    /// cos θw.
    COS_THETA_W = "cos_theta_w" ["–"],
    /// θs, the saddle angle.
    THETA_S = "theta_s" ["rad"],
    /// φ = θh − θs, the hip's rolling angle on the saddle (cp = R φ).
    PHI = "phi" ["rad"],
    /// θb, the upper-body angle.
    THETA_B = "theta_b" ["rad"],
    /// θ̇w.
    THETA_W_DOT = "theta_w_dot" ["rad/s"],
    /// θ̇s.
    THETA_S_DOT = "theta_s_dot" ["rad/s"],
    /// φ̇.
    PHI_DOT = "phi_dot" ["rad/s"],
    /// θ̇b.
    THETA_B_DOT = "theta_b_dot" ["rad/s"],
    /// ω_ref, the episode's reference wheel speed.
    OMEGA_REF = "omega_ref" ["rad/s"],
    /// θ̇w − ω_ref.
    SPEED_ERROR = "speed_error" ["rad/s"],
    /// θw − (θw0 + ω_ref t), the wheel-angle tracking error, clipped to ±WHEEL_ERROR_CLIP.
    WHEEL_ERROR = "wheel_error" ["rad"],
    /// t / time_limit.
    TIME_FRACTION = "time_fraction" ["–"],
    /// mbp − cp (0 where the MBP is undefined).
    MBP_MINUS_CP = "mbp_minus_cp" ["m"],
    /// P_L / W, the left pedal force (> 0: the foot pushes).
    PEDAL_L = "pedal_L" ["–"],
    /// P_R / W.
    PEDAL_R = "pedal_R" ["–"],
    /// f_saddle / W, the saddle's normal force.
    F_SADDLE = "f_saddle" ["–"],
    /// The previous action's τb entry (in [−1, 1]), so that a policy can be penalised for its rate.
    PREV_ACTION = "prev_action_b" ["–"],
    /// The previous action's τtL entry.
    PREV_ACTION_TL = "prev_action_tL" ["–"],
    /// The previous action's τtR entry.
    PREV_ACTION_TR = "prev_action_tR" ["–"],
}

/// The base entries, present in every observation.
pub const BASE_SIZE: usize = FIELDS.len();

/// The muscle activation block (`actuator = "muscle"`, `env/actuator.rs`): each joint's
/// agonist and antagonist activations in [0, 1], the net torque being τmax (a⁺ − a⁻). Both are
/// state: the same net torque can be reached with more or less co-contraction, and each
/// relaxes at its own rate.
pub mod activation {
    use crate::schema::{Dtype, Field};
    layout! {
        ACTIVATION_FIELDS;
        /// a⁺ of τb, the activation pushing the upper body forward (θb increasing).
        B_POS = "activation_b_pos" ["–"],
        /// a⁻ of τb.
        B_NEG = "activation_b_neg" ["–"],
        /// a⁺ of τtL (pushing the left thigh forward, toward its pedal).
        TL_POS = "activation_tL_pos" ["–"],
        /// a⁻ of τtL.
        TL_NEG = "activation_tL_neg" ["–"],
        /// a⁺ of τtR.
        TR_POS = "activation_tR_pos" ["–"],
        /// a⁻ of τtR.
        TR_NEG = "activation_tR_neg" ["–"],
    }
    pub const SIZE: usize = ACTIVATION_FIELDS.len();
}

/// The rider's body block (`observe_body`, with `bodies`): off by default, since a policy that
/// must infer the body from how the rider moves is the harder benchmark. Its bounds are the
/// heights and masses `Params::from_body` supports, whatever the grid, so that policies trained
/// on one range of bodies see the same observation space on another.
pub mod body {
    use crate::schema::{Dtype, Field};
    layout! {
        BODY_FIELDS;
        /// The rider's height.
        HEIGHT = "body_height" ["m"],
        /// The rider's mass (not counting the unicycle).
        MASS = "body_mass" ["kg"],
    }
    pub const SIZE: usize = BODY_FIELDS.len();
}

/// The most entries any observation has (every block present).
pub const MAX_SIZE: usize = BASE_SIZE + activation::SIZE + body::SIZE;

/// Which optional blocks an environment's observation has, and where each starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Entries of one observation.
    pub size: usize,
    /// Start of the activation block, when present.
    pub activation: Option<usize>,
    /// Start of the body block, when present.
    pub body: Option<usize>,
}

impl Layout {
    pub const BASE: Layout = Layout {
        size: BASE_SIZE,
        activation: None,
        body: None,
    };

    /// The base entries, then the blocks asked for, in their fixed order.
    pub fn new(activation: bool, body: bool) -> Layout {
        let mut layout = Layout::BASE;
        if activation {
            layout.activation = Some(layout.size);
            layout.size += activation::SIZE;
        }
        if body {
            layout.body = Some(layout.size);
            layout.size += body::SIZE;
        }
        layout
    }

    /// The entries of this layout, in order.
    pub fn fields(&self) -> Vec<Field> {
        let mut fields = FIELDS.to_vec();
        if self.activation.is_some() {
            fields.extend_from_slice(activation::ACTIVATION_FIELDS);
        }
        if self.body.is_some() {
            fields.extend_from_slice(body::BODY_FIELDS);
        }
        fields
    }

    /// Whether `width` entries could be an observation of some layout: the controllers read
    /// only the base entries, so they take any.
    pub fn is_width(width: usize) -> bool {
        (BASE_SIZE..=MAX_SIZE).contains(&width)
    }
}

pub const WHEEL_ERROR_CLIP: f64 = 10.0;

/// What a feedback controller needs, read back from an observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    pub omega_ref: f64,
    pub wheel_error: f64,
    /// The muscles' (a⁺, a⁻) per joint, where the row has the activation block (a row of
    /// `actuator = "muscle"`: every such layout is `BASE_SIZE + activation::SIZE` wide, or
    /// that plus the body block; no layout without it has those widths).
    pub activations: Option<[[f64; 2]; NU]>,
}

/// What a feedback controller reads of one observation row (of any layout's width).
pub fn decode(obs: &[f32]) -> Decoded {
    let o = |i: usize| obs[i] as f64;
    let theta_w = o(SIN_THETA_W).atan2(o(COS_THETA_W)).rem_euclid(std::f64::consts::TAU);
    let theta_s = o(THETA_S);
    Decoded {
        q: [theta_w, theta_s, theta_s + o(PHI), o(THETA_B)],
        qd: [
            o(THETA_W_DOT),
            o(THETA_S_DOT),
            o(THETA_S_DOT) + o(PHI_DOT),
            o(THETA_B_DOT),
        ],
        omega_ref: o(OMEGA_REF),
        wheel_error: o(WHEEL_ERROR),
        activations: [Layout::new(true, false), Layout::new(true, true)]
            .iter()
            .any(|l| l.size == obs.len())
            .then(|| std::array::from_fn(|k| [o(BASE_SIZE + 2 * k), o(BASE_SIZE + 2 * k + 1)])),
    }
}
