//! Folders of images as numbered frames: what `placectl detect` and `bench detect` read when
//! they are given a directory (or one image) instead of a route.

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// An image file and its frame number.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameFile {
    /// Frame number: the last run of digits in the file stem, or the 1-based index in name
    /// order when some file has no number or two files share one.
    pub frame: u64,
    /// The file.
    pub path: PathBuf,
}

/// Inclusive frame ranges, e.g. `398-795` or `1-10,20,30-40`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameRanges(pub Vec<(u64, u64)>);

impl FrameRanges {
    /// Whether `f` is in any range.
    pub fn contains(&self, f: u64) -> bool {
        self.0.iter().any(|&(a, b)| a <= f && f <= b)
    }
}

impl std::str::FromStr for FrameRanges {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let mut v = Vec::new();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (a, b) = match part.split_once('-') {
                Some((a, b)) => (a.trim(), b.trim()),
                None => (part, part),
            };
            let a: u64 = a
                .parse()
                .map_err(|_| format!("bad frame number {a:?} in {s:?}"))?;
            let b: u64 = b
                .parse()
                .map_err(|_| format!("bad frame number {b:?} in {s:?}"))?;
            if a > b {
                return Err(format!("empty frame range {a}-{b}"));
            }
            v.push((a, b));
        }
        if v.is_empty() {
            return Err("no frame range given".into());
        }
        Ok(FrameRanges(v))
    }
}

fn is_image(p: &Path) -> bool {
    matches!(
        p.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref(),
        Some("png" | "jpg" | "jpeg")
    )
}

fn number_in(stem: &str) -> Option<u64> {
    let digits: String = stem
        .chars()
        .rev()
        .skip_while(|c| !c.is_ascii_digit())
        .take_while(|c| c.is_ascii_digit())
        .collect();
    if digits.is_empty() {
        return None;
    }
    digits.chars().rev().collect::<String>().parse().ok()
}

fn invalid(path: &Path, msg: String) -> Error {
    Error::Invalid {
        path: path.to_path_buf(),
        msg,
    }
}

/// Lists the images of a directory (PNG and JPEG, sorted by name) or a single file, numbered.
pub fn list_frames(input: &Path, ranges: Option<&FrameRanges>) -> Result<Vec<FrameFile>> {
    let mut paths: Vec<PathBuf> = if input.is_dir() {
        std::fs::read_dir(input)
            .map_err(|source| Error::Io {
                path: input.to_path_buf(),
                source,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && is_image(p))
            .collect()
    } else if input.is_file() {
        vec![input.to_path_buf()]
    } else {
        return Err(invalid(input, "no such file or directory".into()));
    };
    paths.sort();
    if paths.is_empty() {
        return Err(invalid(input, "no PNG or JPEG images found".into()));
    }
    let nums: Vec<Option<u64>> = paths
        .iter()
        .map(|p| p.file_stem().and_then(|s| s.to_str()).and_then(number_in))
        .collect();
    let mut sorted: Vec<u64> = nums.iter().flatten().copied().collect();
    sorted.sort_unstable();
    sorted.dedup();
    let numbered = sorted.len() == paths.len();
    let mut frames: Vec<FrameFile> = paths
        .into_iter()
        .zip(nums)
        .enumerate()
        .map(|(i, (path, n))| FrameFile {
            frame: if numbered { n.unwrap() } else { i as u64 + 1 },
            path,
        })
        .collect();
    if let Some(r) = ranges {
        frames.retain(|f| r.contains(f.frame));
        if frames.is_empty() {
            return Err(invalid(
                input,
                format!("no frame is in the range {:?}", r.0),
            ));
        }
    }
    frames.sort_by_key(|f| f.frame);
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse() {
        let r: FrameRanges = "398-795".parse().unwrap();
        assert!(r.contains(398) && r.contains(795) && !r.contains(397));
        let r: FrameRanges = "1-3, 7".parse().unwrap();
        assert!(r.contains(7) && !r.contains(5));
        assert!("5-1".parse::<FrameRanges>().is_err());
        assert!("a-b".parse::<FrameRanges>().is_err());
        assert!("".parse::<FrameRanges>().is_err());
    }

    #[test]
    fn numbers_from_names() {
        assert_eq!(number_in("000123"), Some(123));
        assert_eq!(number_in("crop001001a"), Some(1001));
        assert_eq!(number_in("frame"), None);
    }
}
