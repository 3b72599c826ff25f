//! rosbag2 folders: the file list of a `ros2 bag record` folder, from its `metadata.yaml`.
//!
//! A rosbag2 recording is a folder holding `metadata.yaml` and the storage files (`NAME_0.mcap`,
//! `NAME_1.mcap`, …, or `.mcap.zstd` with file compression). The files are read in the order of
//! `rosbag2_bagfile_information.relative_file_paths`, which [`bag_files`] returns. Only that
//! list is read from the YAML: a block sequence of plain or quoted names under the key; every
//! other key is ignored. A name must stay inside the folder (no absolute path, no `..`).
//!
//! Pure: the caller reads the file and opens the storage files.

use thiserror::Error;

/// Why a `metadata.yaml` gives no file list.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum Rosbag2Error {
    /// No `relative_file_paths` key.
    #[error("metadata.yaml has no relative_file_paths list (not a rosbag2 folder?)")]
    NoFileList,
    /// The list has no entries.
    #[error("metadata.yaml line {line}: relative_file_paths lists no file")]
    EmptyList {
        /// 1-based line of the key.
        line: usize,
    },
    /// An entry that is not a usable file name.
    #[error("metadata.yaml line {line}: {detail}")]
    BadEntry {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        detail: String,
    },
}

/// The storage files of a rosbag2 folder, in recording order, from the text of its
/// `metadata.yaml`.
pub fn bag_files(metadata_yaml: &str) -> Result<Vec<String>, Rosbag2Error> {
    let mut lines = metadata_yaml.lines().enumerate();
    let (key_line, key_indent) = lines
        .by_ref()
        .find_map(|(i, l)| {
            let body = l.trim_start();
            let rest = body.strip_prefix("relative_file_paths:")?;
            rest.trim()
                .is_empty()
                .then_some((i + 1, l.len() - body.len()))
        })
        .ok_or(Rosbag2Error::NoFileList)?;
    let mut files = Vec::new();
    for (i, l) in lines {
        let body = l.trim_start();
        if body.is_empty() || body.starts_with('#') {
            continue;
        }
        let indent = l.len() - body.len();
        let Some(item) = body.strip_prefix('-') else {
            if indent <= key_indent {
                break;
            }
            return Err(Rosbag2Error::BadEntry {
                line: i + 1,
                detail: format!("expected a list entry \"- FILE\", found {body:?}"),
            });
        };
        if indent < key_indent {
            break;
        }
        files.push(entry(item.trim(), i + 1)?);
    }
    if files.is_empty() {
        return Err(Rosbag2Error::EmptyList { line: key_line });
    }
    Ok(files)
}

/// One list entry: a plain or quoted file name inside the folder.
fn entry(text: &str, line: usize) -> Result<String, Rosbag2Error> {
    let bad = |detail: String| Rosbag2Error::BadEntry { line, detail };
    let name = match text.as_bytes().first() {
        Some(&q @ (b'"' | b'\'')) => {
            let inner = text
                .get(1..)
                .and_then(|t| t.strip_suffix(char::from(q)))
                .ok_or_else(|| bad(format!("unterminated quoted name {text:?}")))?;
            inner.to_string()
        }
        _ => text
            .split(" #")
            .next()
            .unwrap_or_default()
            .trim()
            .to_string(),
    };
    if name.is_empty() {
        return Err(bad("empty file name".into()));
    }
    let escapes = name.starts_with('/')
        || name.starts_with('\\')
        || name.split(['/', '\\']).any(|part| part == "..")
        || name.contains(':');
    if escapes {
        return Err(bad(format!("file {name:?} is not inside the bag folder")));
    }
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const METADATA: &str = "rosbag2_bagfile_information:
  version: 5
  storage_identifier: mcap
  duration:
    nanoseconds: 10000000000
  relative_file_paths:
    - rec_0.mcap
    - 'rec_1.mcap'
    - \"rec_2.mcap.zstd\"
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  files:
    - path: rec_0.mcap
";

    #[test]
    fn the_files_in_recording_order() {
        assert_eq!(
            bag_files(METADATA).unwrap(),
            ["rec_0.mcap", "rec_1.mcap", "rec_2.mcap.zstd"]
        );
        // A list at the key's own indentation is YAML too.
        let flat = "relative_file_paths:\n- a.mcap\n- b.mcap\nfiles: []\n";
        assert_eq!(bag_files(flat).unwrap(), ["a.mcap", "b.mcap"]);
    }

    #[test]
    fn bad_lists_are_named_by_line() {
        assert_eq!(bag_files("version: 5\n"), Err(Rosbag2Error::NoFileList));
        assert_eq!(
            bag_files("x:\n  relative_file_paths:\n  files: []\n"),
            Err(Rosbag2Error::EmptyList { line: 2 })
        );
        for (text, line) in [
            ("relative_file_paths:\n  - ../etc/passwd\n", 2),
            ("relative_file_paths:\n  - /abs.mcap\n", 2),
            ("relative_file_paths:\n  - a.mcap\n  - 'b.mcap\n", 3),
            ("relative_file_paths:\n  - a.mcap\n    nested: 1\n", 3),
            ("relative_file_paths:\n  -\n", 2),
        ] {
            match bag_files(text) {
                Err(Rosbag2Error::BadEntry { line: l, .. }) => assert_eq!(l, line, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
    }
}
