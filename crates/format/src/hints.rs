//! The remedies an error message adds to what the format itself knows. The format names what is
//! wrong and the tool that writes each kind ([`Kind::producer`]); how the user runs that tool is
//! not the format's to know, so a program that runs the tools some other way (zonal-cli gives
//! every tool the Make targets) sets [`Hints`] once, before it opens or writes anything.

use crate::Kind;
use std::sync::OnceLock;

/// What error messages suggest.
#[derive(Clone, Copy, Debug)]
pub struct Hints {
    /// How to re-create an artifact of a kind, after "rerun " (default: [`Kind::producer`]).
    pub rerun: fn(Kind) -> &'static str,
    /// Appended to "write the output elsewhere" when the disk is full (default: nothing).
    pub elsewhere: &'static str,
}

static HINTS: OnceLock<Hints> = OnceLock::new();

/// Sets the hints for this process; the first call wins.
pub fn set(hints: Hints) {
    let _ = HINTS.set(hints);
}

/// How to re-create an artifact of `kind`.
pub fn rerun(kind: Kind) -> &'static str {
    HINTS.get().map_or_else(|| kind.producer(), |h| (h.rerun)(kind))
}

/// How to write the output elsewhere, if the program knows (starting with a space), else "".
pub fn elsewhere() -> &'static str {
    HINTS.get().map_or("", |h| h.elsewhere)
}
