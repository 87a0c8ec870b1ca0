//! What MuJoCo's attributes are, as data, in one place: which hold numbers (and whether they may
//! be negative or empty), where an attribute takes keywords instead, which name an element of
//! which kind (what reference repair follows), and which name an actuator's transmission (what
//! the body graph, the design space and the copying of limbs read). Everything not listed is
//! left alone and written back as it was: MuJoCo is the judge of it.

use super::doc::ElementRef;

/// The kinds of named element that other elements refer to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// `<body>`.
    Body,
    /// `<joint>`, `<freejoint>`.
    Joint,
    /// `<geom>`.
    Geom,
    /// `<site>`.
    Site,
    /// `<fixed>`, `<spatial>` tendons.
    Tendon,
    /// Any actuator.
    Actuator,
}

impl Kind {
    /// The kind a body-tree tag defines.
    pub fn of_tag(tag: &str) -> Option<Kind> {
        Some(match tag {
            "body" => Kind::Body,
            "joint" | "freejoint" => Kind::Joint,
            "geom" => Kind::Geom,
            "site" => Kind::Site,
            _ => return None,
        })
    }
}

/// Whether a number attribute may be negative.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sign {
    /// Any finite number.
    Any,
    /// Sizes, masses, densities, damping...: never below zero (except where [`signed_here`] says).
    NonNegative,
}

/// Attributes that hold numbers wherever they appear (on elements and in `<default>` classes).
const NUMBERS: &[(&str, Sign)] = &[
    ("pos", Sign::Any),
    ("quat", Sign::Any),
    ("axisangle", Sign::Any),
    ("euler", Sign::Any),
    ("xyaxes", Sign::Any),
    ("zaxis", Sign::Any),
    ("fromto", Sign::Any),
    ("size", Sign::NonNegative),
    ("axis", Sign::Any),
    ("range", Sign::Any),
    ("ctrlrange", Sign::Any),
    ("forcerange", Sign::Any),
    ("actuatorfrcrange", Sign::Any),
    ("gear", Sign::Any),
    ("kp", Sign::Any),
    ("kv", Sign::Any),
    ("mass", Sign::NonNegative),
    ("density", Sign::NonNegative),
    ("damping", Sign::NonNegative),
    ("stiffness", Sign::Any),
    ("armature", Sign::NonNegative),
    ("frictionloss", Sign::NonNegative),
    ("margin", Sign::Any),
    ("gap", Sign::Any),
    ("timestep", Sign::NonNegative),
    ("gravity", Sign::Any),
    ("ref", Sign::Any),
    ("springref", Sign::Any),
    ("diaginertia", Sign::NonNegative),
    ("fullinertia", Sign::Any),
    ("friction", Sign::Any),
    ("solref", Sign::Any),
    ("solimp", Sign::Any),
    ("rgba", Sign::Any),
    ("viscosity", Sign::Any),
    ("wind", Sign::Any),
    ("magnetic", Sign::Any),
    ("ipos", Sign::Any),
    ("iquat", Sign::Any),
    ("springdamper", Sign::Any),
    ("lengthrange", Sign::Any),
    ("qpos", Sign::Any),
    ("qvel", Sign::Any),
    ("ctrl", Sign::Any),
    ("act", Sign::Any),
    ("mpos", Sign::Any),
    ("mquat", Sign::Any),
    ("anchor", Sign::Any),
    ("relpose", Sign::Any),
    ("polycoef", Sign::Any),
    ("torquescale", Sign::Any),
];

/// Attributes that may not be empty where given: MuJoCo 3.17's compiler crashes the process (an
/// uncaught `std::bad_optional_access`, found by `nge-fuzz`) instead of reporting an error.
const NOT_EMPTY: &[(&str, &str)] = &[("connect", "anchor")];

/// The attribute that names what an actuator drives, in the order MuJoCo looks for one.
pub const TRANSMISSION: &[&str] = &["joint", "jointinparent", "tendon", "site", "cranksite", "body"];

/// Attributes of an actuator that name further parts of its transmission.
pub const TRANSMISSION_AUX: &[&str] = &["slidersite", "refsite"];

/// How an attribute changes when its element's frame is reflected (a mirrored copy of a limb).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mirror {
    /// A point or direction (`pos`, a light's `dir`): reflected.
    Vector,
    /// The orientation (`quat`, `axisangle`, `euler`, `xyaxes`, `zaxis`, whichever is given):
    /// conjugated by the reflection, written as `quat`.
    Orientation,
    /// Two points (`fromto`): both reflected.
    Segment,
    /// A joint axis: a hinge's is a pseudo-vector (reflected and negated), a slide's a vector.
    Axis,
    /// A full inertia matrix (`fullinertia`): `M I M`.
    Inertia,
}

/// The elements of the body tree that have a frame of their own.
const FRAMED: &[&str] = &["body", "frame", "geom", "site", "joint", "camera", "light", "inertial"];
/// Those with an orientation and end points of their own (a joint has neither).
const ORIENTED: &[&str] = &["body", "frame", "geom", "site", "camera", "light", "inertial"];

/// What mirroring changes, in the order it is written: the attribute (for `Orientation`, the one
/// written), the rule, and the tags it applies to.
pub const MIRROR: &[(&str, Mirror, &[&str])] = &[
    ("pos", Mirror::Vector, FRAMED),
    ("quat", Mirror::Orientation, ORIENTED),
    ("fromto", Mirror::Segment, ORIENTED),
    ("axis", Mirror::Axis, &["joint"]),
    ("dir", Mirror::Vector, &["light"]),
    ("fullinertia", Mirror::Inertia, &["inertial"]),
];

/// The attributes that give an orientation, any one of which MuJoCo reads.
pub const ORIENTATION: &[&str] = &["quat", "axisangle", "euler", "xyaxes", "zaxis"];

/// Actuator attributes that say how strong it is, and the actuator tags each applies to (`None`:
/// every actuator): what the design space bounds and Pert-Graph perturbs.
pub const STRENGTH: &[(&str, Option<&str>)] = &[("gear", None), ("kp", Some("position"))];

/// Whether a strength attribute of [`STRENGTH`] applies to an actuator with this tag.
pub fn strength_applies(tag: &str, attr: &str) -> bool {
    STRENGTH.iter().any(|&(a, only)| a == attr && only.is_none_or(|t| t == tag))
}

/// How an attribute's value must read, if it is a number attribute of this element.
pub fn numbers(tag: &str, attr: &str, value: &str) -> Option<Sign> {
    if is_keyword(tag, attr, value) {
        return None;
    }
    NUMBERS.iter().find(|(a, _)| *a == attr).map(|(_, s)| *s)
}

/// Whether an empty value of this number attribute is refused.
pub fn must_not_be_empty(tag: &str, attr: &str) -> bool {
    NOT_EMPTY.contains(&(tag, attr))
}

/// Number attributes that take keywords on some elements (`<flag gravity="disable">`).
fn is_keyword(tag: &str, attr: &str, value: &str) -> bool {
    tag == "flag" || (attr == "range" && value.trim().is_empty())
}

/// Where MuJoCo allows a negative value for an otherwise non-negative attribute.
pub fn signed_here(tag: &str, attr: &str) -> bool {
    // A plane's or hfield's size, and a `<size>`-like use in <flexcomp>, are not geometric extents.
    attr == "size" && matches!(tag, "flexcomp" | "composite" | "replicate" | "texture")
}

/// The kind of element an attribute of `e` names, for an element inside `section` (`actuator`,
/// `sensor`, `tendon`, `contact`, `equality`, ...).
pub fn reference(section: &str, e: ElementRef, attr: &str) -> Option<Kind> {
    Some(match (section, attr) {
        (_, "joint" | "jointinparent" | "joint1" | "joint2") => Kind::Joint,
        (_, "tendon" | "tendon1" | "tendon2") => Kind::Tendon,
        (_, "site" | "refsite" | "cranksite" | "slidersite" | "sidesite" | "site1" | "site2") => Kind::Site,
        (_, "body" | "body1" | "body2" | "target") => Kind::Body,
        (_, "geom" | "geom1" | "geom2") => Kind::Geom,
        ("sensor", "actuator") => Kind::Actuator,
        ("sensor", "objname") => object_kind(e.attr("objtype"))?,
        ("sensor", "refname") => object_kind(e.attr("reftype"))?,
        _ => return None,
    })
}

/// The kind an `objtype`/`reftype` keyword names.
fn object_kind(t: Option<&str>) -> Option<Kind> {
    Some(match t? {
        "body" | "xbody" => Kind::Body,
        "joint" => Kind::Joint,
        "geom" => Kind::Geom,
        "site" => Kind::Site,
        "tendon" => Kind::Tendon,
        "actuator" => Kind::Actuator,
        _ => return None,
    })
}
