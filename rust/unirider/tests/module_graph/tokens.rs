//! The checker's tokenizer: identifiers, `::` and the punctuation a `use` tree and a module
//! block need, each with its line; comments, strings, char literals and numbers dropped.

#[derive(Clone, Debug, PartialEq)]
pub enum Tok {
    Ident(String),
    /// `::`
    Sep,
    Open,
    Close,
    Semi,
    Comma,
    Star,
    Other(char),
}

fn is_ident_start(c: char) -> bool {
    c.is_alphabetic() || c == '_'
}

fn is_ident_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Skips a (raw) string literal whose opening quote is at `chars[i]` preceded by `hashes`
/// `#`s (raw when `raw`); returns the index after it.
fn skip_string(chars: &[char], mut i: usize, raw: bool, hashes: usize) -> usize {
    i += 1;
    while i < chars.len() {
        match chars[i] {
            '\\' if !raw => i += 2,
            '"' if (0..hashes).all(|k| chars.get(i + 1 + k) == Some(&'#')) => return i + 1 + hashes,
            _ => i += 1,
        }
    }
    i
}

/// Skips a block comment, nested ones included, that opens at `chars[i]`; returns the index
/// after it.
fn skip_block_comment(chars: &[char], mut i: usize) -> usize {
    let mut depth = 0;
    while i < chars.len() {
        if chars[i] == '/' && chars.get(i + 1) == Some(&'*') {
            depth += 1;
            i += 2;
        } else if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
            depth -= 1;
            i += 2;
            if depth == 0 {
                break;
            }
        } else {
            i += 1;
        }
    }
    i
}

/// Skips a char literal ('a', '\n', '\u{1F600}') or the quote of a lifetime or a label ('a,
/// 'static) at `chars[i]`; returns the index after it.
fn skip_quote(chars: &[char], i: usize) -> usize {
    if chars.get(i + 1) == Some(&'\\') {
        let mut i = i + 2;
        while i < chars.len() && chars[i] != '\'' {
            i += 1;
        }
        i + 1
    } else if chars.get(i + 2) == Some(&'\'') {
        i + 3
    } else {
        i + 1
    }
}

/// Where to go on from the letter at `chars[i]` when it starts a literal or a raw identifier
/// rather than an identifier (r"…", r#"…"#, b"…", br"…", b'x', r#ident): past the string, to
/// the quote of a byte char (lexed as a char literal next), or to the identifier after `r#`.
/// None for a plain identifier.
fn literal_prefix(chars: &[char], i: usize) -> Option<usize> {
    let mut j = i;
    if chars[j] == 'b' && matches!(chars.get(j + 1), Some('"') | Some('\'') | Some('r')) {
        j += 1;
    }
    let raw = chars[j] == 'r' && matches!(chars.get(j + 1), Some('"') | Some('#'));
    if raw {
        let mut k = j + 1;
        while chars.get(k) == Some(&'#') {
            k += 1;
        }
        if chars.get(k) == Some(&'"') {
            return Some(skip_string(chars, k, true, k - j - 1));
        }
        if k == j + 2 && chars.get(k).is_some_and(|&c| is_ident_start(c)) {
            return Some(k); // r#ident: the identifier itself follows
        }
    }
    if j > i && chars[j] == '"' {
        return Some(skip_string(chars, j, false, 0));
    }
    if j > i && chars[j] == '\'' {
        return Some(j); // b'x': handled as a char literal next round
    }
    None
}

/// Skips a number literal (`1_000`, `0x1F`, `2.5e-3`, `1u64`; not the `..` of a range) at
/// `chars[i]`; returns the index after it.
fn skip_number(chars: &[char], mut i: usize) -> usize {
    while i < chars.len() && (is_ident_char(chars[i]) || (chars[i] == '.' && chars.get(i + 1) != Some(&'.'))) {
        i += 1;
    }
    i
}

fn punctuation(c: char) -> Tok {
    match c {
        '{' => Tok::Open,
        '}' => Tok::Close,
        ';' => Tok::Semi,
        ',' => Tok::Comma,
        '*' => Tok::Star,
        other => Tok::Other(other),
    }
}

/// Tokens with their line numbers; comments, strings, char literals and numbers dropped.
pub fn tokenize(src: &str) -> Vec<(Tok, usize)> {
    let chars: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    while i < chars.len() {
        let (c, next, start) = (chars[i], chars.get(i + 1).copied(), i);
        if c.is_whitespace() {
            i += 1;
        } else if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            i = skip_block_comment(&chars, i);
        } else if c == '"' {
            i = skip_string(&chars, i, false, 0);
        } else if c == '\'' {
            i = skip_quote(&chars, i);
        } else if is_ident_start(c) {
            match literal_prefix(&chars, i) {
                Some(after) => i = after,
                None => {
                    while i < chars.len() && is_ident_char(chars[i]) {
                        i += 1;
                    }
                    out.push((Tok::Ident(chars[start..i].iter().collect()), line));
                }
            }
        } else if c.is_ascii_digit() {
            i = skip_number(&chars, i);
        } else if c == ':' && next == Some(':') {
            out.push((Tok::Sep, line));
            i += 2;
        } else {
            out.push((punctuation(c), line));
            i += 1;
        }
        line += chars[start..i.min(chars.len())].iter().filter(|&&c| c == '\n').count();
    }
    out
}
