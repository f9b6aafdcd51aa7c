//! The saved adapter (`adapter.json`): a self-describing, versioned file
//! with the robot, unit, controller, control rate, calibration and fit it
//! came from ([`AdapterFile`], format 2), and the loader of the format-1
//! files written before it.
//!
//! # Format 2
//!
//! ```text
//! {
//!   "format": 2,
//!   "convention": "u = W dp + b; W row-major: row i = output command channel i, ...",
//!   "channels": [{"name": "lin_x", "unit": "m"}, ..., {"name": "rot_z", "unit": "rad"}],
//!   "rotation": "rotation_vector",
//!   "frame": "tcp_in_base",
//!   "w_shape": [6, 6],
//!   "w": [[W00, W01, ..., W05], ..., [W50, ..., W55]],
//!   "b": [b0, ..., b5],
//!   "params": { "update": {...}, "ridge": 0.0, "limits": {...}, "max_obs_norm": 1.0 },
//!   "rls_initial_covariance": [[...7...], ...7 rows...],   (RLS only)
//!   "online": { "w": [[...]], "b": [...], "rls_covariance": [[...]], "stats": {...} },   (only once updated)
//!   "provenance": {
//!     "calibrated_on": {"robot": "fr3", "unit": "fr3-unit-2", "controller": "droid", "control_rate_hz": 15.0},
//!     "calibration": {"pattern": "random", "trajectories": 10, "steps": 50, "seed": 0},
//!     "fit": {"pairs": 500, "rejected": 0, "rms_residual": [...6...], "excitation": [...6...]}
//!   }
//! }
//! ```
//!
//! `w` and `b` are the calibrated starting point `W0`, `b0`; `w[i][j]` is the
//! weight of input state-delta channel `j` in output command channel `i`, so
//! `u_i = Σ_j w[i][j] Δp_j + b_i`. Channels, in order: `lin_x`, `lin_y`,
//! `lin_z` (m per control tick) and `rot_x`, `rot_y`, `rot_z` (rotation
//! vector, axis · angle, rad per control tick), of the TCP in the robot's
//! base frame, for both `Δp` and `u`. A file that states another channel
//! layout, unit or rotation convention is refused, not converted.
//! `provenance` is `null` for an adapter saved without one.
//!
//! # Format 1 (legacy)
//!
//! What `space calibrate` wrote before format 2: the adapter's fields with
//! every matrix as nalgebra's flat **column-major** array (36 numbers for
//! `W`, so numpy's default row-major reshape gives `Wᵀ`) and no `format`
//! key, no provenance. It still loads ([`AdapterFile::load`]), as
//! [`AdapterFile::is_legacy`]; [`AdapterFile::check_setup`] then has
//! nothing to check and says so ([`SetupCheck::NoProvenance`]).

use super::{ActionAdapter, AdapterParams, AdapterStats, CalibrationFit, Mat7, ValidAdapterParams};
use crate::calib::CalibPattern;
use crate::{Error, Mat6, Result, Vec6};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The format [`AdapterFile::to_json`] writes.
pub const ADAPTER_FORMAT: u32 = 2;

/// The text of format 2's `"convention"` key: how `w` and `b` are laid out.
pub const W_CONVENTION: &str = "u = W dp + b; W row-major: row i = output command channel i, \
     column j = input state-delta channel j (u_i = sum_j w[i][j] dp_j + b[i]); channels in \
     `channels` order, for both dp and u, per control tick, TCP in the robot's base frame; \
     w and b are the calibrated starting point W0, b0";

/// The channels of `Δp` and `u`, in order, with their units (per control tick).
pub const CHANNELS: [(&str, &str); 6] = [
    ("lin_x", "m"),
    ("lin_y", "m"),
    ("lin_z", "m"),
    ("rot_x", "rad"),
    ("rot_y", "rad"),
    ("rot_z", "rad"),
];

/// Format 2's `"rotation"`: the rotation channels are a rotation vector.
const ROTATION: &str = "rotation_vector";
/// Format 2's `"frame"`: TCP deltas in the robot's base frame.
const FRAME: &str = "tcp_in_base";

/// The setup an adapter was calibrated on, or is about to be deployed on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdapterSetup {
    /// Robot model, e.g. `"fr3"`, `"ur5"`.
    pub robot: String,
    /// Hardware unit of that model, e.g. `"fr3-unit-2"` (a serial number on
    /// a real robot).
    pub unit: String,
    /// The low-level controller that executes the commands, e.g. `"droid"`.
    pub controller: String,
    /// Control (policy) rate, Hz: one `Δp` and one `u` per `1 / control_rate_hz` s.
    pub control_rate_hz: f64,
}

impl std::fmt::Display for AdapterSetup {
    /// `fr3 (droid controller) at 15 Hz`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({} controller) at {} Hz",
            self.robot, self.controller, self.control_rate_hz
        )
    }
}

/// How the calibration data was recorded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CalibrationRecord {
    /// The calibration motion.
    pub pattern: CalibPattern,
    /// Trajectories M.
    pub trajectories: usize,
    /// Control ticks per trajectory K (M × K pairs were recorded).
    pub steps: usize,
    /// Seed of the calibration motion (and of a simulator's sensor noise).
    pub seed: u64,
}

/// What the closed-form fit reported ([`CalibrationFit`] without the
/// matrices the file holds anyway).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitRecord {
    /// Finite `(Δp, u)` pairs used.
    pub pairs: usize,
    /// Pairs rejected as non-finite.
    pub rejected: usize,
    /// Root-mean-square residual `|W Δp + b − u|` per output command channel,
    /// `[m ×3; rad ×3]` per tick.
    pub rms_residual: [f64; 6],
    /// Eigenvalues of the centred `Δp` covariance per pair, ascending, (m or
    /// rad)²: how well each direction was excited.
    pub excitation: [f64; 6],
}

impl FitRecord {
    /// The record of `fit`.
    pub fn of(fit: &CalibrationFit) -> Self {
        Self {
            pairs: fit.pairs,
            rejected: fit.rejected,
            rms_residual: fit.rmse.into(),
            excitation: fit.excitation.into(),
        }
    }
}

/// Where and how an adapter was calibrated (format 2's `"provenance"`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdapterProvenance {
    /// The robot, unit, controller and rate of the calibration run.
    pub calibrated_on: AdapterSetup,
    /// The calibration motion.
    pub calibration: CalibrationRecord,
    /// The fit.
    pub fit: FitRecord,
}

/// What [`AdapterFile::check_setup`] found, when the adapter may be used.
#[derive(Clone, Debug, PartialEq)]
pub enum SetupCheck {
    /// Same robot, unit, controller and control rate.
    Matches,
    /// Same robot, controller and rate, another hardware unit: usable (the
    /// online update adapts it), worth a warning.
    OtherUnit {
        /// The unit it was calibrated on.
        recorded: String,
        /// The unit of this run.
        deployed: String,
    },
    /// A legacy file (format 1) or one saved without provenance: nothing
    /// to check against.
    NoProvenance,
}

/// A saved Action Adapter with its provenance (see the [module docs](self)).
///
/// ```
/// use space_core::adapter::{AdapterFile, AdapterSetup, SetupCheck};
/// use space_core::{ActionAdapter, AdapterParams, Mat6, Vec6};
/// let adapter = ActionAdapter::new(Mat6::identity() * 2.0, Vec6::zeros(), AdapterParams::default().check()?);
/// let file = AdapterFile::new(adapter, None);
/// let back = AdapterFile::from_json(&file.to_json()?)?;
/// assert_eq!(back.adapter(), file.adapter());
/// assert_eq!(back.format(), 2);
/// let here = AdapterSetup { robot: "fr3".into(), unit: "fr3-unit-1".into(),
///                           controller: "droid".into(), control_rate_hz: 15.0 };
/// assert_eq!(back.check_setup("adapter.json", &here)?, SetupCheck::NoProvenance);
/// # Ok::<(), space_core::Error>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct AdapterFile {
    adapter: ActionAdapter,
    provenance: Option<AdapterProvenance>,
    format: u32,
}

impl AdapterFile {
    /// A file (format [`ADAPTER_FORMAT`]) holding `adapter`, with the
    /// calibration run it came from if known.
    pub fn new(adapter: ActionAdapter, provenance: Option<AdapterProvenance>) -> Self {
        Self {
            adapter,
            provenance,
            format: ADAPTER_FORMAT,
        }
    }

    /// The adapter.
    pub fn adapter(&self) -> &ActionAdapter {
        &self.adapter
    }

    /// The adapter, by value.
    pub fn into_adapter(self) -> ActionAdapter {
        self.adapter
    }

    /// Where and how it was calibrated; `None` for a legacy file or one saved
    /// without provenance.
    pub fn provenance(&self) -> Option<&AdapterProvenance> {
        self.provenance.as_ref()
    }

    /// The format it was read from: 1 (legacy) or 2; [`ADAPTER_FORMAT`] for
    /// a file built with [`AdapterFile::new`].
    pub fn format(&self) -> u32 {
        self.format
    }

    /// True for a format-1 file (written before format 2; no provenance).
    pub fn is_legacy(&self) -> bool {
        self.format == 1
    }

    /// One phrase for a report: `legacy, no provenance`, `no provenance`, or
    /// `calibrated on fr3 (droid controller) at 15 Hz, unit fr3-unit-2`.
    pub fn origin(&self) -> String {
        match (&self.provenance, self.is_legacy()) {
            (_, true) => "legacy, no provenance".into(),
            (None, false) => "no provenance".into(),
            (Some(p), false) => format!(
                "calibrated on {}, unit {}",
                p.calibrated_on, p.calibrated_on.unit
            ),
        }
    }

    /// Whether the adapter may drive `deployed`. `file` names it in the
    /// error (the path as given).
    ///
    /// Errors: [`Error::AdapterMismatch`] when it was calibrated on another
    /// robot model, controller or control rate (its `W` maps another
    /// controller's, or another tick length's, motion). Another hardware unit
    /// of the same model is [`SetupCheck::OtherUnit`], not an error; no
    /// provenance is [`SetupCheck::NoProvenance`].
    pub fn check_setup(&self, file: &str, deployed: &AdapterSetup) -> Result<SetupCheck> {
        let Some(p) = &self.provenance else {
            return Ok(SetupCheck::NoProvenance);
        };
        let rec = &p.calibrated_on;
        let same_rate = (rec.control_rate_hz - deployed.control_rate_hz).abs()
            <= 1e-9
                * rec
                    .control_rate_hz
                    .abs()
                    .max(deployed.control_rate_hz.abs());
        if rec.robot != deployed.robot || rec.controller != deployed.controller || !same_rate {
            return Err(Error::AdapterMismatch {
                file: file.into(),
                recorded: rec.to_string(),
                deployed: deployed.to_string(),
            });
        }
        if rec.unit != deployed.unit {
            return Ok(SetupCheck::OtherUnit {
                recorded: rec.unit.clone(),
                deployed: deployed.unit.clone(),
            });
        }
        Ok(SetupCheck::Matches)
    }

    /// The file as format-2 JSON.
    pub fn to_json(&self) -> Result<String> {
        let repr = FileV2::of(&self.adapter, self.provenance.clone());
        serde_json::to_string_pretty(&repr).map_err(|source| Error::Json {
            what: "action adapter".into(),
            source,
        })
    }

    /// A file from format-2 or format-1 JSON. The parameters are validated
    /// again and every number must be finite.
    pub fn from_json(s: &str) -> Result<Self> {
        Self::parse(s, "adapter JSON")
    }

    fn parse(s: &str, file: &str) -> Result<Self> {
        let json_err = |source| Error::Json {
            what: file.into(),
            source,
        };
        let value: serde_json::Value = serde_json::from_str(s).map_err(json_err)?;
        let bad = |reason: String| Error::AdapterFile {
            file: file.into(),
            reason,
        };
        let file = match value.get("format") {
            None => {
                let v1: FileV1 = serde_json::from_value(value).map_err(json_err)?;
                Self {
                    adapter: v1.into_adapter(),
                    provenance: None,
                    format: 1,
                }
            }
            Some(f) if f.as_u64() == Some(2) => {
                let v2: FileV2 = serde_json::from_value(value).map_err(json_err)?;
                let (adapter, provenance) = v2.into_parts().map_err(bad)?;
                Self {
                    adapter,
                    provenance,
                    format: 2,
                }
            }
            Some(f) => {
                return Err(bad(format!(
                    "unsupported adapter file format {f} (this build reads formats 1 and 2)"
                )))
            }
        };
        let a = &file.adapter;
        let finite =
            a.w0.iter()
                .chain(a.b0.iter())
                .chain(a.w.iter())
                .chain(a.b.iter())
                .chain(a.p0.iter())
                .chain(a.p.iter())
                .all(|v| v.is_finite());
        if !finite {
            return Err(Error::NonFinite {
                what: "adapter parameters in JSON",
            });
        }
        Ok(file)
    }

    /// Save as format-2 JSON, atomically (temp file + rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        let json = self.to_json()?;
        crate::util::write_atomic(path, json.as_bytes())
    }

    /// Load a file written by [`AdapterFile::save`] (format 2) or by the
    /// format-1 writer; errors name the file.
    pub fn load(path: &Path) -> Result<Self> {
        let s = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&s, &path.display().to_string())
    }
}

/// Format 1: the serde derive of the adapter's fields as they were
/// (nalgebra matrices as flat column-major arrays).
#[derive(Deserialize)]
struct FileV1 {
    w0: Mat6,
    b0: Vec6,
    w: Mat6,
    b: Vec6,
    p0: Mat7,
    p: Mat7,
    params: ValidAdapterParams,
    stats: AdapterStats,
}

impl FileV1 {
    fn into_adapter(self) -> ActionAdapter {
        ActionAdapter {
            w0: self.w0,
            b0: self.b0,
            w: self.w,
            b: self.b,
            p0: self.p0,
            p: self.p,
            params: self.params,
            stats: self.stats,
        }
    }
}

#[derive(Serialize, Deserialize)]
struct ChannelRepr {
    name: String,
    unit: String,
}

/// The adapter's state after online updates (format 2's `"online"`).
#[derive(Serialize, Deserialize)]
struct OnlineRepr {
    w: Vec<Vec<f64>>,
    b: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rls_covariance: Option<Vec<Vec<f64>>>,
    stats: AdapterStats,
}

/// Format 2, as written.
#[derive(Serialize, Deserialize)]
struct FileV2 {
    format: u32,
    convention: String,
    channels: Vec<ChannelRepr>,
    rotation: String,
    frame: String,
    w_shape: [usize; 2],
    w: Vec<Vec<f64>>,
    b: Vec<f64>,
    params: AdapterParams,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rls_initial_covariance: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    online: Option<OnlineRepr>,
    provenance: Option<AdapterProvenance>,
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect())
        .collect()
}

fn matrix<const N: usize>(
    name: &str,
    rows: &[Vec<f64>],
) -> std::result::Result<nalgebra::SMatrix<f64, N, N>, String> {
    if rows.len() != N || rows.iter().any(|r| r.len() != N) {
        let shape: Vec<usize> = rows.iter().map(Vec::len).collect();
        return Err(format!(
            "`{name}` must be {N} rows of {N} numbers (row-major), got rows of lengths {shape:?}"
        ));
    }
    Ok(nalgebra::SMatrix::from_fn(|r, c| rows[r][c]))
}

fn vector(name: &str, v: &[f64]) -> std::result::Result<Vec6, String> {
    if v.len() != 6 {
        return Err(format!("`{name}` must be 6 numbers, got {}", v.len()));
    }
    Ok(Vec6::from_column_slice(v))
}

impl FileV2 {
    fn of(a: &ActionAdapter, provenance: Option<AdapterProvenance>) -> Self {
        let rls = matches!(a.params().update, super::UpdateRule::Rls { .. });
        let updated =
            a.w != a.w0 || a.b != a.b0 || a.p != a.p0 || a.stats != AdapterStats::default();
        Self {
            format: ADAPTER_FORMAT,
            convention: W_CONVENTION.into(),
            channels: CHANNELS
                .iter()
                .map(|(name, unit)| ChannelRepr {
                    name: (*name).into(),
                    unit: (*unit).into(),
                })
                .collect(),
            rotation: ROTATION.into(),
            frame: FRAME.into(),
            w_shape: [6, 6],
            w: rows(&a.w0),
            b: a.b0.iter().copied().collect(),
            params: *a.params(),
            rls_initial_covariance: rls.then(|| rows(&a.p0)),
            online: updated.then(|| OnlineRepr {
                w: rows(&a.w),
                b: a.b.iter().copied().collect(),
                rls_covariance: rls.then(|| rows(&a.p)),
                stats: a.stats,
            }),
            provenance,
        }
    }

    fn into_parts(self) -> std::result::Result<(ActionAdapter, Option<AdapterProvenance>), String> {
        let layout_ok = self.channels.len() == CHANNELS.len()
            && self
                .channels
                .iter()
                .zip(CHANNELS)
                .all(|(c, (name, unit))| c.name == name && c.unit == unit);
        if !layout_ok {
            let got: Vec<String> = self
                .channels
                .iter()
                .map(|c| format!("{} ({})", c.name, c.unit))
                .collect();
            return Err(format!(
                "channels are [{}]; this build reads only lin_x, lin_y, lin_z (m), rot_x, rot_y, rot_z (rad)",
                got.join(", ")
            ));
        }
        if self.rotation != ROTATION {
            return Err(format!(
                "rotation `{}`: this build reads only `{ROTATION}` (axis · angle, rad)",
                self.rotation
            ));
        }
        if self.frame != FRAME {
            return Err(format!(
                "frame `{}`: this build reads only `{FRAME}` (TCP deltas in the base frame)",
                self.frame
            ));
        }
        if self.w_shape != [6, 6] {
            return Err(format!("w_shape {:?}: must be [6, 6]", self.w_shape));
        }
        let params = self.params.check().map_err(|e| e.to_string())?;
        let w0 = matrix::<6>("w", &self.w)?;
        let b0 = vector("b", &self.b)?;
        let mut a = ActionAdapter::new(w0, b0, params);
        let rls = matches!(params.get().update, super::UpdateRule::Rls { .. });
        match (&self.rls_initial_covariance, rls) {
            (Some(p0), true) => {
                a.p0 = matrix::<7>("rls_initial_covariance", p0)?;
                a.p = a.p0;
            }
            (None, true) => return Err("an RLS adapter needs `rls_initial_covariance`".into()),
            (Some(_), false) => {
                return Err("`rls_initial_covariance` is for an RLS adapter only".into())
            }
            (None, false) => {}
        }
        if let Some(online) = &self.online {
            a.w = matrix::<6>("online.w", &online.w)?;
            a.b = vector("online.b", &online.b)?;
            a.p = match (&online.rls_covariance, rls) {
                (Some(p), true) => matrix::<7>("online.rls_covariance", p)?,
                (None, false) => a.p0,
                (None, true) => {
                    return Err("an updated RLS adapter needs `online.rls_covariance`".into())
                }
                (Some(_), false) => {
                    return Err("`online.rls_covariance` is for an RLS adapter only".into())
                }
            };
            a.stats = online.stats;
        }
        Ok((a, self.provenance))
    }
}
