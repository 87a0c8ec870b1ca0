//! Checks every numeric attribute of a tree before anything uses it ([`super::schema`] says which
//! they are): numbers must parse, be finite and not absurd, sizes and masses must not be negative. Unknown elements and attributes are left alone
//! (MuJoCo is the judge of those, and they are written back as they were).

use super::doc::ElementRef;
use super::error::Result;
use super::schema::{self, Sign};
use super::view::{bad, parse_nums};

/// The largest magnitude a number may have. Far beyond any robot's size, mass or gain (steel's
/// Young's modulus is 2e11), yet small enough that products of a few stay finite: a box of size
/// 1e300 makes MuJoCo's contact frames NaN, a fatal error that ends the process.
pub const MAX_MAGNITUDE: f64 = 1e15;

/// Checks the numbers of this element and everything below it.
pub fn check_numbers(root: ElementRef) -> Result<()> {
    for e in root.descendants() {
        check_element(e)?;
    }
    Ok(())
}

fn check_element(e: ElementRef) -> Result<()> {
    for (k, v) in e.attrs() {
        let Some(sign) = schema::numbers(e.tag(), k, v) else { continue };
        let nums = parse_nums(v).map_err(|m| bad(e, k, v, &m))?;
        if nums.is_empty() && schema::must_not_be_empty(e.tag(), k) {
            return Err(bad(e, k, v, "needs numbers"));
        }
        if let Some(x) = nums.iter().find(|x| x.abs() > MAX_MAGNITUDE) {
            return Err(bad(
                e,
                k,
                v,
                &format!("{x:e} is absurd (beyond ±{MAX_MAGNITUDE:e}: MuJoCo's contact math overflows)"),
            ));
        }
        if sign == Sign::NonNegative && nums.iter().any(|&x| x < 0.0) && !schema::signed_here(e.tag(), k) {
            return Err(bad(e, k, v, "must not be negative"));
        }
    }
    Ok(())
}
