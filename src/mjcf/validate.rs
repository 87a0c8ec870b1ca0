//! Checks every numeric attribute of a tree before anything uses it: numbers must parse and be
//! finite, sizes and masses must not be negative. Unknown elements and attributes are left alone
//! (MuJoCo is the judge of those, and they are written back as they were).

use super::doc::Element;
use super::error::Result;
use super::view::{bad, parse_nums};

/// Attributes that hold numbers wherever they appear.
const NUMERIC: &[&str] = &[
    "pos",
    "quat",
    "axisangle",
    "euler",
    "xyaxes",
    "zaxis",
    "fromto",
    "size",
    "axis",
    "range",
    "ctrlrange",
    "forcerange",
    "actuatorfrcrange",
    "gear",
    "kp",
    "kv",
    "mass",
    "density",
    "damping",
    "stiffness",
    "armature",
    "frictionloss",
    "margin",
    "gap",
    "timestep",
    "gravity",
    "ref",
    "springref",
    "diaginertia",
    "fullinertia",
    "friction",
    "solref",
    "solimp",
    "rgba",
    "viscosity",
    "wind",
    "magnetic",
    "ipos",
    "iquat",
    "springdamper",
    "lengthrange",
    "qpos",
    "qvel",
    "ctrl",
    "act",
    "mpos",
    "mquat",
    "anchor",
    "relpose",
    "polycoef",
    "torquescale",
];

/// Attributes that may not be empty where given: MuJoCo 3.17's compiler crashes the process (an
/// uncaught `std::bad_optional_access`, found by `nge-fuzz`) instead of reporting an error.
const NOT_EMPTY: &[(&str, &str)] = &[("connect", "anchor")];

/// Attributes that may not be negative.
const NON_NEGATIVE: &[&str] =
    &["size", "mass", "density", "damping", "armature", "frictionloss", "timestep", "diaginertia"];

/// Checks the numbers of this element and everything below it.
pub fn check_numbers(root: &Element) -> Result<()> {
    for e in root.descendants() {
        check_element(e)?;
    }
    Ok(())
}

fn check_element(e: &Element) -> Result<()> {
    for (k, v) in &e.attrs {
        if !NUMERIC.contains(&k.as_str()) || is_keyword(&e.tag, k, v) {
            continue;
        }
        let nums = parse_nums(v).map_err(|m| bad(e, k, v, &m))?;
        if nums.is_empty() && NOT_EMPTY.contains(&(e.tag.as_str(), k.as_str())) {
            return Err(bad(e, k, v, "needs numbers"));
        }
        if NON_NEGATIVE.contains(&k.as_str()) && nums.iter().any(|&x| x < 0.0) && !signed_here(e, k) {
            return Err(bad(e, k, v, "must not be negative"));
        }
    }
    Ok(())
}

/// Attributes in the numeric list that take keywords on some elements (`<flag gravity="disable">`).
fn is_keyword(tag: &str, attr: &str, value: &str) -> bool {
    tag == "flag" || (attr == "range" && value.trim().is_empty())
}

/// Where MuJoCo allows a negative value for an otherwise non-negative name.
fn signed_here(e: &Element, attr: &str) -> bool {
    // A plane's or hfield's size, and a `<size>`-like use in <flexcomp>, are not geometric extents.
    attr == "size" && matches!(e.tag.as_str(), "flexcomp" | "composite" | "replicate" | "texture")
}
