//! What the examples share: reading their flags.

/// The value given after `flag` on the command line, if any.
pub fn value(args: &[String], flag: &str) -> Option<String> {
    args.iter()
        .position(|a| a == flag)
        .and_then(|i| args.get(i + 1))
        .cloned()
}
