//! Errors in user input, located in their file.
//!
//! Every problem with a task or a mission becomes an [`InputError`]: a
//! message that starts with `path:line:column`, and, when the source is text,
//! a snippet with a caret under the offending text (miette). The CLI exits
//! with code 2 on any of them.

use std::ops::Range;
use std::path::Path;

use miette::{NamedSource, SourceSpan};

/// A problem with user input: a message located in its file, with the
/// source snippet when there is one.
#[derive(Debug)]
pub struct InputError(Box<Inner>);

#[derive(Debug, thiserror::Error, miette::Diagnostic)]
#[error("{location}: {message}")]
struct Inner {
    message: String,
    location: String,
    line: Option<usize>,
    column: Option<usize>,
    #[source_code]
    src: Option<NamedSource<String>>,
    #[label("{label}")]
    span: Option<SourceSpan>,
    label: String,
    #[help]
    help: Option<String>,
    /// The vertices of the city the error is about, by name (a picture of
    /// the city marks them).
    places: Vec<String>,
}

/// The 1-based line and column (in characters) of byte `offset` of `src`.
pub fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(src.len());
    while !src.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &src[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

impl InputError {
    /// An error about the text `src` of `path`, at bytes `span`.
    pub fn at(
        path: &Path,
        src: &str,
        span: Range<usize>,
        message: impl Into<String>,
        label: impl Into<String>,
        help: Option<String>,
    ) -> Self {
        let (line, column) = line_col(src, span.start);
        let shown = path.display().to_string();
        InputError(Box::new(Inner {
            message: message.into(),
            location: format!("{shown}:{line}:{column}"),
            line: Some(line),
            column: Some(column),
            src: Some(NamedSource::new(shown, src.to_owned())),
            span: Some((span.start, span.end.saturating_sub(span.start)).into()),
            label: label.into(),
            help,
            places: Vec::new(),
        }))
    }

    /// An error about the file `path` as a whole.
    pub fn file(path: &Path, message: impl Into<String>) -> Self {
        Self::about(path.display().to_string(), message.into())
    }

    /// An error about a command-line flag, `flag` (as typed, `--tls-ca`).
    pub fn flag(flag: &str, message: impl Into<String>) -> Self {
        Self::about(flag.to_owned(), message.into())
    }

    /// An error about `location` as a whole (no line, no snippet).
    fn about(location: String, message: String) -> Self {
        InputError(Box::new(Inner {
            message,
            location,
            line: None,
            column: None,
            src: None,
            span: None,
            label: String::new(),
            help: None,
            places: Vec::new(),
        }))
    }

    /// Adds advice to the error.
    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.0.help = Some(help.into());
        self
    }

    /// Names the vertices of the city the error is about.
    pub fn with_places(mut self, places: impl IntoIterator<Item = String>) -> Self {
        self.0.places.extend(places);
        self
    }

    /// The vertices of the city the error is about, by name.
    pub fn places(&self) -> &[String] {
        &self.0.places
    }

    /// The message without its location.
    pub fn message(&self) -> &str {
        &self.0.message
    }

    /// The 1-based line, when the error has a position.
    pub fn line(&self) -> Option<usize> {
        self.0.line
    }

    /// The 1-based column, when the error has a position.
    pub fn column(&self) -> Option<usize> {
        self.0.column
    }

    /// The advice, if any.
    pub fn help(&self) -> Option<&str> {
        self.0.help.as_deref()
    }
}

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for InputError {}

impl miette::Diagnostic for InputError {
    fn help<'a>(&'a self) -> Option<Box<dyn std::fmt::Display + 'a>> {
        self.0.help()
    }

    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        self.0.source_code()
    }

    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        self.0.labels()
    }
}

/// Reads a text file, refusing empty, binary and non-UTF-8 files.
///
/// # Errors
/// The file cannot be read, is empty, holds a NUL byte, or is not UTF-8;
/// the error names the position of the first offending byte.
pub fn read_text(path: &Path) -> Result<String, InputError> {
    decode_text(path, read_capped(path)?)
}

/// The largest input file read (a task, a mission, a table): 16 MiB, far
/// beyond any real one, so that a wrong path (a device, a huge log) fails
/// at once instead of filling memory.
pub const MAX_INPUT_BYTES: u64 = 16 << 20;

/// Reads a whole input file of at most [`MAX_INPUT_BYTES`].
///
/// # Errors
/// An unreadable file, or a larger one (naming the file and the limit).
pub fn read_capped(path: &Path) -> Result<Vec<u8>, InputError> {
    use std::io::Read;
    let file = std::fs::File::open(path)
        .map_err(|e| InputError::file(path, format!("cannot read the file: {e}")))?;
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| InputError::file(path, format!("cannot read the file: {e}")))?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(InputError::file(
            path,
            format!(
                "the file is larger than {} MiB, the limit for an input file",
                MAX_INPUT_BYTES >> 20
            ),
        ));
    }
    Ok(bytes)
}

/// Decodes the bytes of a text file; see [`read_text`].
///
/// # Errors
/// As for [`read_text`].
pub fn decode_text(path: &Path, bytes: Vec<u8>) -> Result<String, InputError> {
    if bytes.is_empty() {
        return Err(InputError::at(path, "", 0..0, "the file is empty", "nothing here", None));
    }
    let bad = |at: usize, what: &str| {
        // Show the text with the offending byte made visible: the valid
        // prefix, a replacement character under the caret, then the rest of
        // that line as far as it decodes.
        let prefix = String::from_utf8_lossy(&bytes[..at]).into_owned();
        let rest = &bytes[at + 1..];
        let line_end = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        let tail = String::from_utf8_lossy(&rest[..line_end]).replace('\0', "\u{2400}");
        let shown = format!("{prefix}\u{fffd}{tail}");
        let start = prefix.len();
        InputError::at(
            path,
            &shown,
            start..start + '\u{fffd}'.len_utf8(),
            format!("{what} (byte {at}); expected a text file"),
            "not text",
            Some("is this the right file?".into()),
        )
    };
    if let Some(at) = bytes.iter().position(|&b| b == 0) {
        return Err(bad(at, "binary file: NUL byte"));
    }
    String::from_utf8(bytes.clone()).map_err(|e| bad(e.utf8_error().valid_up_to(), "not UTF-8"))
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn line_col_counts_characters() {
        assert_eq!(line_col("ab\ncεd", 0), (1, 1));
        assert_eq!(line_col("ab\ncεd", 3), (2, 1));
        assert_eq!(line_col("ab\ncεd", 6), (2, 3));
        assert_eq!(line_col("ab", 99), (1, 3));
    }

    #[test]
    fn refuses_empty_binary_and_non_utf8() {
        let p = Path::new("t.re");
        assert_eq!(decode_text(p, vec![]).unwrap_err().message(), "the file is empty");
        let e = decode_text(p, b"L1\nL2\0x".to_vec()).unwrap_err();
        assert_eq!((e.line(), e.column()), (Some(2), Some(3)));
        assert!(e.to_string().starts_with("t.re:2:3: binary file"), "{e}");
        let e = decode_text(p, vec![b'L', 0xff]).unwrap_err();
        assert!(e.to_string().starts_with("t.re:1:2: not UTF-8"), "{e}");
        assert_eq!(decode_text(p, b"L1".to_vec()).unwrap(), "L1");
    }
}
