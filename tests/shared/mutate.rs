//! Shared by the property-based fuzz tests of `placed-dataset` and `placed-eval` (included with
//! `#[path]`): mutations of a valid text file and the alphabet they draw from.

use proptest::prelude::*;

/// Edits of a valid file: replace, insert or delete a character from CSV's own alphabet (the
/// characters that change a parse), at byte positions taken modulo the text's length.
pub fn mutate(text: &str, edits: &[(usize, u8, char)]) -> String {
    let mut b: Vec<char> = text.chars().collect();
    for &(pos, op, c) in edits {
        if b.is_empty() {
            b.push(c);
            continue;
        }
        let i = pos % b.len();
        match op % 3 {
            0 => b[i] = c,
            1 => b.insert(i, c),
            _ => {
                b.remove(i);
            }
        }
    }
    b.into_iter().collect()
}

/// Characters that change a CSV parse: separators, signs, digits, exponents, the letters of
/// NaN and inf, quotes, a byte-order mark, other whitespace.
pub fn alphabet() -> impl Strategy<Value = char> {
    prop::sample::select(vec![
        ',', '\n', '\r', '-', '.', 'e', 'E', '+', '0', '1', '2', '5', '9', ' ', 'N', 'a', 'i', 'n',
        'f', '"', '#', '\u{feff}', 'é', '\t',
    ])
}
