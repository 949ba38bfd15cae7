//! `Gains`: the gains of the active law (the DSC's or the line-preview law's), and the
//! checks both laws' gains share (the notch, the estimates' projection bounds).

use super::dsc::DscGains;
use super::line_preview::LinePreviewGains;
use super::ControllerKind;
use crate::error::ParameterError;

/// The gains of one control law: the DSC's (also the comparison law's) or the
/// line-preview controller's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gains {
    /// Gains of `ControllerKind::Dsc` and `ControllerKind::NoLineCompensation`.
    Dsc(DscGains),
    /// Gains of `ControllerKind::LinePreview`.
    LinePreview(LinePreviewGains),
}

impl From<DscGains> for Gains {
    fn from(g: DscGains) -> Self {
        Self::Dsc(g)
    }
}

impl From<LinePreviewGains> for Gains {
    fn from(g: LinePreviewGains) -> Self {
        Self::LinePreview(g)
    }
}

impl Gains {
    /// The default gains of the law `kind` runs.
    pub fn default_for(kind: ControllerKind) -> Self {
        match kind {
            ControllerKind::Dsc | ControllerKind::NoLineCompensation => {
                Self::Dsc(DscGains::default())
            }
            ControllerKind::LinePreview => Self::LinePreview(LinePreviewGains::default()),
        }
    }

    /// The name of the gains type (`"DscGains"` or `"LinePreviewGains"`).
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Dsc(_) => "DscGains",
            Self::LinePreview(_) => "LinePreviewGains",
        }
    }

    /// The field names of these gains, in declaration order.
    pub fn fields(&self) -> &'static [&'static str] {
        match self {
            Self::Dsc(_) => DscGains::FIELDS,
            Self::LinePreview(_) => LinePreviewGains::FIELDS,
        }
    }

    /// The value of a field, or `None` for a name these gains do not have.
    pub fn get(&self, name: &str) -> Option<f64> {
        match self {
            Self::Dsc(g) => g.get(name),
            Self::LinePreview(g) => g.get(name),
        }
    }

    /// All fields as `(name, value)` pairs, in declaration order.
    pub fn to_pairs(&self) -> Vec<(&'static str, f64)> {
        match self {
            Self::Dsc(g) => g.to_pairs(),
            Self::LinePreview(g) => g.to_pairs(),
        }
    }

    /// Checks every field against its domain.
    pub fn validate(&self) -> Result<(), ParameterError> {
        match self {
            Self::Dsc(g) => g.validate(),
            Self::LinePreview(g) => g.validate(),
        }
    }

    /// Whether these gains are of the law `kind` runs.
    pub fn is_for(&self, kind: ControllerKind) -> bool {
        matches!(
            (self, kind),
            (
                Self::Dsc(_),
                ControllerKind::Dsc | ControllerKind::NoLineCompensation
            ) | (Self::LinePreview(_), ControllerKind::LinePreview)
        )
    }

    /// Refuses gains of another law than the one `kind` runs, naming both.
    pub fn check_for(&self, kind: ControllerKind) -> Result<(), ParameterError> {
        if self.is_for(kind) {
            return Ok(());
        }
        Err(ParameterError::other(
            "gains",
            self.type_name(),
            format!(
                "{} with controller = {}",
                Self::default_for(kind).type_name(),
                kind.name()
            ),
        ))
    }

    /// These gains with the fields `overrides` set by name, validated. A name these gains
    /// do not have is refused: named as another law's gain when it is one (so that no gain
    /// is accepted and silently ignored), with the list of this law's fields otherwise.
    pub fn with_overrides<'a>(
        self,
        kind: ControllerKind,
        overrides: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<Self, ParameterError> {
        self.check_for(kind)?;
        let mut g = self;
        for (name, value) in overrides {
            let set = match &mut g {
                Self::Dsc(d) if DscGains::FIELDS.contains(&name) => d.set(name, value),
                Self::LinePreview(l) if LinePreviewGains::FIELDS.contains(&name) => {
                    l.set(name, value)
                }
                _ => Err(Self::refusal(kind, g.fields(), name, value)),
            };
            set?;
        }
        g.validate()?;
        Ok(g)
    }

    /// The refusal of a gain `name` the law of `kind` (fields `own`) does not have.
    fn refusal(kind: ControllerKind, own: &[&str], name: &str, value: f64) -> ParameterError {
        let other = |fields: &[&str]| fields.contains(&name);
        let lp = name.strip_prefix("lp_");
        let allowed = if kind == ControllerKind::LinePreview
            && lp.is_some_and(|n| LinePreviewGains::FIELDS.contains(&n))
        {
            format!(
                "a gain of the line-preview controller: they are named without the lp_ \
                 prefix, here {}",
                lp.unwrap_or(name)
            )
        } else if kind == ControllerKind::LinePreview && other(DscGains::FIELDS) {
            format!(
                "a gain of controller = line-preview (LinePreviewGains); {name} is a gain of \
                 the DSC (controller = dsc or no-line-compensation), which line-preview does \
                 not use"
            )
        } else if kind != ControllerKind::LinePreview && other(LinePreviewGains::FIELDS) {
            format!(
                "a gain of controller = {} (DscGains); {name} is a gain of the line-preview \
                 controller, which {} does not use",
                kind.name(),
                kind.name()
            )
        } else {
            format!(
                "a gain of controller = {}: one of {}",
                kind.name(),
                own.join(", ")
            )
        };
        ParameterError::other(name, format!("{value}"), allowed)
    }
}

/// Checks the notch's settings: a frequency in [0, 200] Hz (0: off), a quality factor in
/// [0.1, 20] (the frequency is checked against the control period by `Notch::new`).
pub(crate) fn check_notch(freq: f64, q: f64) -> Result<(), ParameterError> {
    if !(freq.is_finite() && (0.0..=200.0).contains(&freq)) {
        return Err(ParameterError::new(
            "notch_freq",
            freq,
            "a frequency in [0, 200] Hz (0: no notch), below 0.45/dt",
        ));
    }
    if !(q.is_finite() && (0.1..=20.0).contains(&q)) {
        return Err(ParameterError::new(
            "notch_q",
            q,
            "a quality factor in [0.1, 20]",
        ));
    }
    Ok(())
}

/// Checks the projection bounds of the estimates `(lo name, lo, hi name, hi)` of `b`,
/// `F_f` and `d_f`: finite, ordered, and the friction bounds >= 0.
pub(crate) fn check_estimate_bounds(
    bounds: [(&str, f64, &str, f64); 3],
) -> Result<(), ParameterError> {
    for (lo, vmin, hi, vmax) in bounds {
        for (name, value) in [(lo, vmin), (hi, vmax)] {
            if !value.is_finite() {
                return Err(ParameterError::new(name, value, "a finite value"));
            }
        }
        if vmin > vmax {
            return Err(ParameterError::new(
                lo,
                vmin,
                format!("{lo} <= {hi} = {vmax}"),
            ));
        }
    }
    let [(b_lo, b_min, ..), (f_lo, f_min, ..), _] = bounds;
    if b_min < 0.0 {
        return Err(ParameterError::new(
            b_lo,
            b_min,
            "a viscous friction bound >= 0",
        ));
    }
    if f_min < 0.0 {
        return Err(ParameterError::new(
            f_lo,
            f_min,
            "a Coulomb friction bound >= 0",
        ));
    }
    Ok(())
}
