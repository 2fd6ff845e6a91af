//! The case file (TOML) as serde structs, with every default in one place.
//!
//! Non-dimensional units throughout (paper section 2.1): lengths in D, speeds in U,
//! density 1, so nu = 1/Re. Every number taken from the paper or a cited method is a
//! named key here with that value as its default, and the doc comment says where it came from.

use serde::{Deserialize, Serialize};

/// A whole case file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Case name; defaults to the file stem.
    #[serde(default)]
    pub name: String,
    pub domain: Domain,
    /// One or more fluid rectangles (`[[fluid]]`).
    pub fluid: Vec<FluidRegion>,
    #[serde(default)]
    pub physics: Physics,
    pub resolution: Resolution,
    pub time: Time,
    #[serde(default)]
    pub solver: Solver,
    #[serde(default)]
    pub shifting: Shifting,
    #[serde(default)]
    pub free_surface: FreeSurface,
    #[serde(default)]
    pub rhie_chow: RhieChow,
    #[serde(default)]
    pub operators: Operators,
    #[serde(default)]
    pub output: Output,
    #[serde(default)]
    pub checkpoint: Checkpoint,
    /// Inlet conditions; required when a side is `inlet`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inlet: Option<Inlet>,
    /// Outlet conditions (defaults when a side is `outlet`).
    #[serde(default)]
    pub outlet: Outlet,
    /// Solid bodies in the flow (`[[body]]`), e.g. the cylinder.
    #[serde(default, rename = "body", skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<Body>,
    /// Refinement zones (`[[zone]]`, paper section 2.8): nested rectangles of finer
    /// particles; none means uniform particles of `resolution.dx`.
    #[serde(default, rename = "zone", skip_serializing_if = "Vec::is_empty")]
    pub zones: Vec<Zone>,
}

/// A refinement zone (paper section 2.8): a rectangle whose particles have the spacing
/// of its `level`, `resolution.dx / sqrt(3)^level` (eq. 30: each level's spacing is the
/// coarser one's over sqrt 3, as a split of one particle into three gives). Outside
/// every zone the particles are of level 0, `resolution.dx`.
///
/// Rules (checked, `config::validate`; the margins are derived in `src/zones.rs`):
/// - `level` >= 1; a zone of level k >= 2 lies inside one zone of level k - 1, at least
///   two kernel supports of level k - 1 (4 h_{k-1}) inside its edges, so that no
///   particle ever has a neighbour two levels coarser;
/// - zones of one level do not overlap;
/// - a zone lies inside the domain, at least 4 h_0 from every side that is not `open`
///   (walls, inlet, outlet and periodic sides keep level-0 particles for now);
/// - a body lies inside the zone of the level at its centre with the same margin, clear
///   of the finer zones, and gets that level's spacing.
///
/// Each edge is moved to the nearest lattice line of the level below (the domain's
/// lattice of `resolution.dx` for level 1, the parent zone's for deeper levels: at most
/// half a spacing), so that the zones' lattices tile the fluid; the case keeps the
/// values as written.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    /// `[xmin, xmax]` of the rectangle.
    pub x: [f64; 2],
    /// `[ymin, ymax]` of the rectangle.
    pub y: [f64; 2],
    /// Refinement level, 1 for the first zone inside the level-0 particles. No
    /// default: the level is the zone's meaning.
    pub level: u32,
}

/// Deepest refinement level accepted: spacing `dx / 3^4`, 81 times finer than level 0
/// (a bound against typing errors, not a limit of the method).
pub const MAX_ZONE_LEVEL: u32 = 8;

/// Inlet by particle melting (paper section 2.3, Fig. 1), on the `left` side.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Inlet {
    /// Uniform inlet speed U (along +x).
    #[serde(default = "default_inlet_velocity")]
    pub velocity: f64,
    /// Optional profile: pairs `[y, u]`, linearly interpolated (constant beyond the
    /// ends); replaces `velocity` when given.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub profile: Vec<[f64; 2]>,
    /// Inlet dummy columns behind the inlet boundary particles, beyond the dummy layers
    /// needed for kernel support: the reserve that recycling refills (section 2.3).
    #[serde(default = "default_reserve")]
    pub reserve_columns: usize,
    /// Optional Blasius boundary layer over the bed (`[inlet.blasius]`, section 3.1):
    /// u(y) = velocity f'(eta) with the bed the bottom wall line; replaces the uniform
    /// `velocity` (which becomes the free-stream speed U) and excludes `profile`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blasius: Option<BlasiusInlet>,
    /// Optional wave absorption layer after the inlet (`[inlet.absorption]`, section 2.7,
    /// eqs. 27-28): the fluid velocity relaxed toward the inlet profile at its height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absorption: Option<Absorption>,
    /// The inlet's free-surface level follows the flow (section 2.7, after ref. [41]):
    /// where the surface at the entrance of the inlet absorption layer (the band one
    /// layer length wide downstream of it) stands a spacing or more above the top inlet
    /// lane, a lane is added on top; a spacing or more below, the top lane is removed
    /// (`scheme::open_boundary::adjust_inlet_level`). Without an inlet absorption layer
    /// the level is fixed; `false` fixes it always.
    #[serde(default = "default_true")]
    pub moving_level: bool,
}

/// The Blasius layer of the inlet (paper section 3.1: "a velocity profile according to
/// Blasius' solution is imposed in the inlet"; the paper gives neither its thickness nor
/// the plate it grew on). Here it is set by the development length x0: the layer is the
/// one a flat plate grows from a leading edge x0 upstream of the inlet, at Re_x =
/// U x0 / nu = velocity x0 Re, with 99% thickness delta_99 = 4.91 x0 / sqrt(Re_x) and
/// u/U = f'(y sqrt(U / (nu x0))) (Blasius 1908; White, Viscous Fluid Flow, 3rd ed. 2006,
/// eqs. 4-45, 4-46; solved in `blasius`). Above the layer the flow is uniform at U up to
/// the inlet's free surface (f' = 1 to 1e-15 from 10 sqrt(nu x0 / U) above the bed). A
/// development length rather than a plate Reynolds number because it is a length of the
/// case, read beside the domain (Re_x follows from it and `physics.re`); the paper's
/// value is not stated, so a case using this must give its own reason for x0.
/// Requires `domain.bottom = "wall"` (the bed).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BlasiusInlet {
    /// Distance x0 from the plate's leading edge to the inlet line, in D (> 0).
    pub development_length: f64,
}

/// A wave absorption layer (paper section 2.7, after Mayer et al. 1998): over `length`
/// from the open boundary line into the domain, a value phi is relaxed each step to
/// phi (1 - gamma) + gamma phi_target (eqs. 27, 29), gamma = 1 on the boundary line and 0
/// at the layer's inner end, shaped by eq. (28) as `weight` says (`scheme::absorption`
/// has both readings and the measured reflections). `length = 0` is no layer.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Absorption {
    /// Length of the layer along x, in D (>= 0).
    pub length: f64,
    /// The exponent mu of eq. (28); the paper: 3.5 (its weight is that of Fuhrman, Madsen
    /// & Bingham 2006, the paper's ref. [40]).
    #[serde(default = "default_absorption_exponent")]
    pub exponent: f64,
    /// Which end of the layer eq. (28)'s x_r counts from.
    #[serde(default)]
    pub weight: AbsorptionWeight,
    /// Outlet layer only: relax the velocity toward the inlet profile at the same
    /// elevation as well as the free-surface level, as Mayer et al. (1998, the paper's
    /// ref. [39]) relax every field; `false` is the paper's outlet layer (section 2.7:
    /// "solely applied to the free-surface level"), which reflects a long wave by
    /// about 40% (`scheme::absorption`). The inlet layer always relaxes the velocity
    /// (eq. 27) and nothing else.
    #[serde(default = "default_true")]
    pub velocity: bool,
}

/// The shape of an absorption layer's weight, eq. (28).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum AbsorptionWeight {
    /// The paper's ref. [40] (Fuhrman, Madsen & Bingham 2006): eq. (28)'s function is
    /// the weight of the computed value, x_r = 0 at the layer's inner end, so that the
    /// target's weight gamma rises from 0 with zero slope where the layer meets the
    /// flow and steeply only near the boundary line.
    #[default]
    Fuhrman,
    /// Eqs. (27)-(28) as printed, with x_r counted from the boundary line (the only
    /// reading of the printed x_r in which the boundary gets the target): gamma is near
    /// 1 over most of the layer and falls steeply, with slope -5.5 / length, at its
    /// inner end, which reflects a long wave by about 70%.
    AsPrinted,
}

pub fn default_absorption_exponent() -> f64 {
    3.5
}

pub fn default_inlet_velocity() -> f64 {
    1.0
}
pub fn default_reserve() -> usize {
    3
}

fn default_true() -> bool {
    true
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum OutletPressure {
    /// Outlet particles are rows of the pressure Poisson equation (paper section 2.3);
    /// the pressure level is then set by a free surface.
    Solve,
    /// p = 0 in the outer half of the outlet buffer: the pressure level of a domain
    /// without a free surface (p_inf = 0 at the outlet).
    Zero,
}

/// Outlet buffer (paper section 2.3), on the `right` side.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Outlet {
    pub pressure: OutletPressure,
    /// Buffer length in kernel-support diameters (4h); the paper: one.
    pub buffer_supports: f64,
    /// Optional wave absorption layer before the outlet (`[outlet.absorption]`, section
    /// 2.7, eqs. 28-29): the elevation of the free-surface particles in it relaxed toward
    /// the still-water level of the outlet (the top particle row of the fluid that touches
    /// the outlet line), which keeps the outlet level constant (section 3.1). Requires a
    /// free surface (`free_surface.enabled`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub absorption: Option<Absorption>,
}

impl Default for Outlet {
    fn default() -> Self {
        Outlet {
            pressure: OutletPressure::Solve,
            buffer_supports: 1.0,
            absorption: None,
        }
    }
}

/// A solid body: boundary particles on its surface with dummy layers inside.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "shape", rename_all = "kebab-case")]
pub enum Body {
    /// Circular cylinder (section 3).
    Circle { centre: [f64; 2], diameter: f64 },
}

/// What lies on one side of the rectangular domain.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Side {
    /// No-slip wall of boundary particles with dummy layers (paper section 2.3).
    Wall,
    /// Periodic: the opposite side must be periodic too.
    Periodic,
    /// Nothing: the fluid may end there with a free surface. Fluid that leaves through
    /// it (more than one spacing past the side: splash thrown out through an open top)
    /// is removed at the end of the step and counted: `steps.csv` column `left_open`,
    /// and a warning in the log. Through a wall the run stops instead.
    Open,
    /// Inlet by particle melting (left side only), see `[inlet]`.
    Inlet,
    /// Outlet buffer (right side only), see `[outlet]`.
    Outlet,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// `[xmin, xmax]` of the domain; walls lie on these lines.
    pub x: [f64; 2],
    /// `[ymin, ymax]` of the domain.
    pub y: [f64; 2],
    pub left: Side,
    pub right: Side,
    pub bottom: Side,
    pub top: Side,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FluidRegion {
    /// `[xmin, xmax]` of the rectangle, inside the domain.
    pub x: [f64; 2],
    /// `[ymin, ymax]` of the rectangle, inside the domain.
    pub y: [f64; 2],
    /// Optional initial free-surface wave: the top of the rectangle is displaced by
    /// `eta(x) = amplitude * cos(wavenumber * (x - x[0]))`, every particle stretched
    /// vertically in proportion to its height (standing-wave cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_wave: Option<SurfaceWave>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SurfaceWave {
    pub amplitude: f64,
    pub wavenumber: f64,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum InitialVelocity {
    Rest,
    /// u = (U, 0) everywhere, U the reference speed `physics.reference_velocity` (not
    /// an inlet's velocity): an impulsive start of a stream. With an inlet at another
    /// speed the start is not the inlet's stream (inlet velocity 0 and U = 1: the fluid
    /// runs out through the outlet and nothing comes in).
    Uniform,
    /// u = -U cos(2 pi x) sin(2 pi y), v = U sin(2 pi x) cos(2 pi y) (validation-targets.md section 3).
    TaylorGreen,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum InitialPressure {
    Zero,
    /// p = rho g . (x - x_surface): zero at the top of each fluid rectangle.
    Hydrostatic,
    /// p = -U^2/4 (cos 4 pi x + cos 4 pi y).
    TaylorGreen,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Physics {
    /// Reynolds number; kinematic viscosity nu = 1/Re (paper eq. 2).
    pub re: f64,
    /// Body acceleration `[gx, gy]`: gravity (paper: [0, -1/Fr^2]) or a body force.
    pub gravity: [f64; 2],
    /// Reference speed U: scales the shifting distance (eq. 34, U_inf) and the
    /// Taylor-Green amplitude; also the floor of the speed used in the CFL condition.
    pub reference_velocity: f64,
    pub initial_velocity: InitialVelocity,
    pub initial_pressure: InitialPressure,
}

impl Default for Physics {
    fn default() -> Self {
        Physics {
            re: 100.0,
            gravity: [0.0, 0.0],
            reference_velocity: 1.0,
            initial_velocity: InitialVelocity::Rest,
            initial_pressure: InitialPressure::Zero,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Resolution {
    /// Initial particle spacing.
    pub dx: f64,
    /// Smoothing length over spacing. The paper does not state it; 1.3 is the usual
    /// value for the Wendland C2 kernel with support 2h in corrected ISPH (e.g. Lind
    /// et al. 2012 use 1.3), giving about 21 neighbours in 2D.
    #[serde(default = "default_h_over_dx")]
    pub h_over_dx: f64,
    /// Dummy layers behind each wall boundary particle; 0 means enough for full kernel
    /// support: ceil(2h/dx) (paper section 2.3: "full kernel support can be maintained").
    #[serde(default)]
    pub dummy_layers: usize,
}

pub fn default_h_over_dx() -> f64 {
    1.3
}

/// The time step: the smallest of the CFL and body-force conditions (`cfl`,
/// `force_number`) and, with shifting on, the shifting limit; or a fixed `dt`.
///
/// With `[shifting]` on, the third condition: the shift of section 2.9 is an explicit
/// step of size C U dt on the pair repulsion r_avg^2/r, stable while
/// dt <= r^3 V_i / (m C U r_avg^2 V_j) over every pair (m = 2 for two fluid
/// particles, 1 against a wall particle; C_fs at the free surface). Derived in
/// `scheme::time_step::shifting_limit`; it binds only where the flow squeezes
/// particles together (Taylor-Green at dx = 0.02: down to dt 0.0022 near t = 0.17,
/// against the CFL step 0.0065).
/// The viscous term is implicit (eq. 10) and sets no limit. The pressure gradient of
/// the predictor is explicit, but its feedback through the incremental projection
/// multiplies a pressure error by a factor per step that does not depend on dt
/// (it depends on how far the pressure Laplacian is from div(grad) of the corrected
/// operators), so no dt condition can hold it; none is imposed.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Time {
    /// Simulated end time.
    pub t_end: f64,
    /// CFL number: dt <= cfl * h / max(|u|_max, U). The paper does not state it; 0.2 is
    /// within the range used by projection ISPH (Cummins & Rudman 1999: 0.1-0.25).
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// Body-force number: dt <= force_number * sqrt(h / |g|) (Monaghan 1992 force condition).
    #[serde(default = "default_force_number")]
    pub force_number: f64,
    /// Fixed time step; overrides the CFL, force and shifting conditions when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Stop after this many steps even before t_end (0: no limit).
    #[serde(default)]
    pub max_steps: usize,
    /// The time integration of the step (`scheme::positions`): the paper's (eqs. 9, 14,
    /// first order in dt) or the second-order velocity-Verlet form.
    #[serde(default)]
    pub integrator: Integrator,
}

/// `[time] integrator`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Section 2.5 as printed: x* = x^n + dt u^n (eq. 9), the whole pressure impulse
    /// dt grad p^{n+1} from the projection at x*, x^{n+1} = x^n + dt (u^n + u^{n+1})/2
    /// (eq. 14). First order in dt: the velocity is carried along the chord and projected
    /// once, which loses O(dt^2) of a vortex's amplitude per step (README, method notes).
    #[default]
    Paper,
    /// Velocity Verlet with a projected acceleration: x^{n+1} = x^n + dt u^n +
    /// dt^2/2 a^n, u^{n+1} = u^n + dt/2 (a^n + a^{n+1}), a^n extrapolated from the
    /// particle's last two step-mean accelerations, a^{n+1} = nu lap u - grad p^{n+1} + g
    /// at x^{n+1} from the implicit viscous solve and the projection there. Second order
    /// in dt; the first step is the paper's.
    Verlet,
}

pub fn default_cfl() -> f64 {
    0.2
}
pub fn default_force_number() -> f64 {
    0.25
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Preconditioner {
    /// Aggregation algebraic multigrid (src/linalg/amg.rs): iteration count nearly
    /// independent of resolution. For the pressure equation; the viscous equation, which
    /// is diagonally dominant, then uses ILU(0).
    Amg,
    /// Incomplete LU with no fill-in.
    Ilu0,
    /// Diagonal scaling.
    Jacobi,
}

/// How the step's linear systems are solved (`[solver] method`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// BiCGStab with `preconditioner`, to `tolerance` (the default).
    #[default]
    Iterative,
    /// faer's sparse LU of each system every step (src/linalg/direct.rs): exact to
    /// round-off, for small cases and as a reference. Its cost and memory grow faster
    /// than N (fill-in), and it allocates per step; `preconditioner` is not used.
    Direct,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Solver {
    /// Relative residual |b - A x| / |b| at which BiCGStab stops (for `direct` too: the
    /// residual of the LU solve is checked against it).
    pub tolerance: f64,
    pub max_iterations: usize,
    /// `iterative` (BiCGStab, the default) or `direct` ([`Method`]).
    pub method: Method,
    /// Preconditioner of BiCGStab for the pressure equation (and the viscous one, except
    /// that `amg` uses ILU(0) there).
    pub preconditioner: Preconditioner,
    /// Where the time step runs: `cpu` (rayon threads, the default), `gpu` (the wgpu
    /// backend, issue 12: an error when no adapter with f64 shaders exists, and while the
    /// backend is incomplete) or `auto` (a hardware GPU with f64 shaders when there is
    /// one and the backend is complete, the CPU otherwise). `isph run --backend`
    /// overrides it; the run log and `summary.json` say which backend and adapter ran.
    pub backend: BackendChoice,
}

/// The `[solver] backend` of a case (see [`Solver::backend`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BackendChoice {
    #[default]
    Cpu,
    Gpu,
    Auto,
}

impl std::fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BackendChoice::Cpu => "cpu",
            BackendChoice::Gpu => "gpu",
            BackendChoice::Auto => "auto",
        })
    }
}

impl std::str::FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cpu" => Ok(BackendChoice::Cpu),
            "gpu" => Ok(BackendChoice::Gpu),
            "auto" => Ok(BackendChoice::Auto),
            _ => Err(format!("`{s}` is not a backend: use cpu, gpu or auto")),
        }
    }
}

impl Default for Solver {
    fn default() -> Self {
        Solver {
            tolerance: 1e-8,
            max_iterations: 2000,
            method: Method::Iterative,
            preconditioner: Preconditioner::Amg,
            backend: BackendChoice::Cpu,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Shifting {
    pub enabled: bool,
    /// Shift coefficient C of eq. (34); the paper gives 0.01-0.1.
    pub coefficient: f64,
    /// C_fs / C for free-surface particles; the paper gives 0.25-0.5.
    pub free_surface_factor: f64,
}

impl Default for Shifting {
    fn default() -> Self {
        Shifting {
            enabled: true,
            coefficient: 0.05,
            free_surface_factor: 0.5,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FreeSurface {
    /// Detect free-surface particles (section 2.4) and set p = 0 there.
    pub enabled: bool,
    /// Size of the Marrone et al. (2010) scan region, in smoothing lengths h.
    pub scan_radius: f64,
    /// Candidate screening on the smallest eigenvalue of the inverse correction matrix
    /// (Marrone et al. 2010, first step); used for the first detection and to catch
    /// surfaces that appear away from the tracked ones.
    pub eigenvalue_threshold: f64,
    /// Two free-surface particles may not close their gap faster than the step allows
    /// (`scheme::surface_contact`: the pressure impulse that p = 0 leaves out; not in the
    /// paper, whose surface particles never meet in its flows). Off: the paper's step.
    pub contact: bool,
}

impl Default for FreeSurface {
    fn default() -> Self {
        FreeSurface {
            enabled: true,
            scan_radius: 1.0,
            eigenvalue_threshold: 0.75,
            contact: true,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RhieChow {
    /// Use the Rhie-Chow divergence (eqs. 24-26) as the PPE source.
    pub enabled: bool,
}

impl Default for RhieChow {
    fn default() -> Self {
        RhieChow { enabled: true }
    }
}

/// The Laplacian of the viscous predictor (eq. 10) and the pressure equation (eq. 11).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Laplacian {
    /// Schwaiger (2008), the paper's eqs. (3), (5) with their normalisation corrected
    /// (`operators::correction_matrices`): exact on linear fields only.
    #[default]
    Schwaiger,
    /// Fatehi & Manzari (2011, Comput. Math. Appl. 61, 482-498), their new scheme: the
    /// first-order term removed with the corrected gradient and a full 2x2 renormalisation
    /// tensor B_i chosen so that the row, the gradient's own error included, is exact on
    /// every quadratic (`operators::correction_matrices`). Rows where its 3x3 system is
    /// singular, and free-surface rows, keep Schwaiger's.
    FatehiManzari,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Operators {
    /// `schwaiger` (default) or `fatehi-manzari`.
    pub laplacian: Laplacian,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Simulated time between frames (VTU); 0 writes only the first and last.
    pub frame_interval: f64,
    /// Steps between progress lines on stderr (0: none).
    pub log_every: usize,
    /// Free-surface elevation probes: the x of each (inside `domain.x`, no two equal).
    /// Each step appends t and the surface height y at each probe to `surface.csv`
    /// (columns `t, eta_x<X>`; the definition, the highest y where the kernel-sum water
    /// fraction is 1/2, is in `diagnostics::surface`), and `summary.json` gives each
    /// probe's mean, amplitude and spectral peak, the first probe's as
    /// `surface_frequency`. Needs the free surface on. Empty (the default): no probes.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub surface_probes: Vec<f64>,
    /// A regular grid on which the vorticity is written with every frame
    /// (`vorticity/NNNNNN.vti`, listed in `vorticity.pvd`; `diagnostics::vorticity`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vorticity_grid: Option<VorticityGrid>,
    /// Times at which a picture of the free surface and the vorticity contours on
    /// `vorticity_grid` is drawn (`snapshots/t-<T>.svg` and `.png`; like the paper's
    /// Figs. 14-22): at the first step that reaches each. Needs `vorticity_grid`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub snapshot_times: Vec<f64>,
}

/// A rectangle of grid points every `spacing` from its lower-left corner (`[output]
/// vorticity_grid = { x = [..], y = [..], spacing = s }`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VorticityGrid {
    /// `[xmin, xmax]` of the grid.
    pub x: [f64; 2],
    /// `[ymin, ymax]` of the grid.
    pub y: [f64; 2],
    /// Distance between grid points (> 0); at most [`VorticityGrid::MAX_POINTS`] points.
    pub spacing: f64,
}

impl VorticityGrid {
    /// The largest grid accepted: 4 million points, 64 MB per frame as two f64 arrays
    /// (a typo in `spacing` should be an error, not a full disk).
    pub const MAX_POINTS: f64 = 4.0e6;
}

impl Default for Output {
    fn default() -> Self {
        Output {
            frame_interval: 0.0,
            log_every: 100,
            surface_probes: Vec::new(),
            vorticity_grid: None,
            snapshot_times: Vec::new(),
        }
    }
}

/// When the run writes checkpoints (`checkpoints/step-NNNNNNNN.ckpt` in the output
/// directory), from which `isph run --resume DIR` continues it. A checkpoint is also
/// written at the start, at the end and when the run is interrupted (SIGINT, SIGTERM).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Checkpoint {
    /// Steps between checkpoints (0: none by step count).
    pub every_steps: usize,
    /// Wall-clock minutes between checkpoints (0: none by wall-clock time).
    pub every_minutes: f64,
    /// How many of the newest checkpoints to keep (at least 1); more than one keeps a
    /// good one should the newest be damaged.
    pub keep: usize,
}

impl Default for Checkpoint {
    fn default() -> Self {
        Checkpoint {
            every_steps: 500,
            every_minutes: 10.0,
            keep: 2,
        }
    }
}
