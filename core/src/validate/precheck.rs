//! The cheap look at the raw text before the YAML parser runs: file size and bracket nesting,
//! which bound the parser's time on hostile input.

use crate::scenario::ParseError;

/// Largest scenario file read [bytes]: ample for thousands of agents, and it bounds the
/// parser's time on hostile input.
pub const MAX_FILE_BYTES: usize = 16 << 20;
/// Deepest `[`/`{` nesting accepted before parsing: the YAML parser's time grows faster than
/// linearly with nesting depth, and a scenario needs 3.
pub const MAX_FLOW_NESTING: usize = 64;

/// Rejects input that would make the YAML parser slow before it runs.
pub(super) fn precheck(text: &str, origin: &str) -> Result<(), ParseError> {
    let fail = |message: String| {
        Err(ParseError::Syntax {
            origin: origin.to_string(),
            message,
        })
    };
    if text.len() > MAX_FILE_BYTES {
        return fail(format!(
            "the file is {} bytes; scenario files are limited to {} bytes",
            text.len(),
            MAX_FILE_BYTES
        ));
    }
    let (mut depth, mut line) = (0usize, 1usize);
    let (mut quote, mut comment) = (None::<char>, false);
    for c in text.chars() {
        match c {
            '\n' => {
                line += 1;
                comment = false;
                continue;
            }
            _ if comment => continue,
            '\'' | '"' if quote == Some(c) => quote = None,
            '\'' | '"' if quote.is_none() => quote = Some(c),
            '#' if quote.is_none() => comment = true,
            '[' | '{' if quote.is_none() => {
                depth += 1;
                if depth > MAX_FLOW_NESTING {
                    return fail(format!(
                        "line {line}: brackets nested more than {MAX_FLOW_NESTING} deep; a \
                         scenario needs at most 3"
                    ));
                }
            }
            ']' | '}' if quote.is_none() => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}
