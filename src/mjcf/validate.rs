//! Checks every numeric attribute of a tree before anything uses it ([`super::schema`] says which
//! they are): numbers must parse and be finite, sizes and masses must not be negative. Unknown elements and attributes are left alone
//! (MuJoCo is the judge of those, and they are written back as they were).

use super::doc::ElementRef;
use super::error::Result;
use super::schema::{self, Sign};
use super::view::{bad, parse_nums};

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
        if sign == Sign::NonNegative && nums.iter().any(|&x| x < 0.0) && !schema::signed_here(e.tag(), k) {
            return Err(bad(e, k, v, "must not be negative"));
        }
    }
    Ok(())
}
