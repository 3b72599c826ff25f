//! Reading the command line's inputs: a regular file mapped (see `mapped`), standard input
//! (`-`) or another file in blocks of whole lines of about [`BLOCK_BYTES`] (never one string
//! of the whole input), standard input on a
//! thread of its own that reads ahead while the command parses (`StdinBlocks`), with the
//! blocks' buffers handed back for reuse, and errors that name the input and the line.

use std::io::Read as _;
use std::path::Path;

use super::CliError;
use super::mapped::Mapped;

/// The path that names standard input on the command line (`--input -`).
pub const STDIN_PATH: &str = "-";

/// How errors name standard input.
pub const STDIN_NAME: &str = "<stdin>";

/// Whether `path` is `-`, standard input.
pub fn is_stdin(path: &Path) -> bool {
    path.as_os_str() == STDIN_PATH
}

/// The name of an input in messages: the path, or `<stdin>` for `-`.
pub fn input_name(path: &Path) -> String {
    if is_stdin(path) {
        STDIN_NAME.to_string()
    } else {
        path.display().to_string()
    }
}

/// Reads a whole input as UTF-8, naming it in the error: a file, or standard input for `-`.
///
/// Standard input is usually the output of another command, so it is checked for the two
/// ways a pipeline whose first command failed shows: nothing at all, or a last line without
/// its end of line (the writer stopped in the middle of a line).
pub fn read_input(path: &Path) -> Result<String, CliError> {
    if !is_stdin(path) {
        return std::fs::read_to_string(path)
            .map_err(|e| CliError::BadInput(format!("{}: cannot read: {e}", path.display())));
    }
    let mut text = String::new();
    std::io::stdin()
        .lock()
        .read_to_string(&mut text)
        .map_err(|e| CliError::BadInput(format!("{STDIN_NAME}: cannot read: {e}")))?;
    if text.trim().is_empty() {
        return Err(CliError::BadInput(format!(
            "{STDIN_NAME}: empty input, expected a CSV header line (did the command before the pipe fail?)"
        )));
    }
    if !text.ends_with('\n') {
        let line = text.lines().count();
        return Err(CliError::BadInput(format!(
            "{STDIN_NAME}: line {line}: the input ends in the middle of a line (no end of line): it was cut off (did the command before the pipe fail?)"
        )));
    }
    Ok(text)
}

/// An input's text as consecutive blocks, each a run of whole lines (only the last may end
/// without a line end): standard input and files that cannot be mapped (a named pipe, a
/// device) are read in blocks of about [`BLOCK_BYTES`], so that a large input is never
/// copied into one string (fresh memory the size of the input, zeroed and then copied into;
/// for a pipe, a growing one, each doubling of which copies what was read).
///
/// A regular file is mapped instead ([`Mapped`]): one block, the file itself, read where the
/// page cache holds it.
#[derive(Debug, Default)]
pub struct Text {
    blocks: Vec<String>,
    /// The mapped file, checked to be UTF-8 (then `blocks` is empty).
    mapped: Option<Mapped>,
}

/// The size standard input is read in, bytes.
pub const BLOCK_BYTES: usize = 1 << 20;

impl Text {
    /// The text of one string.
    pub fn from_string(text: String) -> Self {
        Self {
            blocks: vec![text],
            mapped: None,
        }
    }

    /// A mapped file as text, or the error naming the line of its first byte that is not
    /// UTF-8.
    fn from_mapped(mapped: Mapped, name: &str) -> Result<Self, CliError> {
        if let Err(e) = std::str::from_utf8(mapped.bytes()) {
            return Err(not_utf8(name, 0, mapped.bytes(), e.valid_up_to()));
        }
        Ok(Self {
            blocks: Vec::new(),
            mapped: Some(mapped),
        })
    }

    /// The mapped file's text, if the text is a mapped file.
    fn mapped_text(&self) -> Option<&str> {
        // SAFETY: the bytes were checked to be UTF-8 when the text was made (`from_mapped`),
        // and the mapping does not change while it is held (the module contract of
        // `Mapped`: inputs are not rewritten while a command reads them).
        self.mapped
            .as_ref()
            .map(|m| unsafe { std::str::from_utf8_unchecked(m.bytes()) })
    }

    /// The blocks, in order (see [`columns::read`]).
    pub fn segments(&self) -> Vec<&str> {
        match self.mapped_text() {
            Some(text) => vec![text],
            None => self.blocks.iter().map(String::as_str).collect(),
        }
    }

    /// The first block (it holds the first line).
    pub fn first(&self) -> &str {
        match self.mapped_text() {
            Some(text) => text,
            None => self.blocks.first().map_or("", String::as_str),
        }
    }

    /// The header is read from the first block: one that holds no line of content (a block of
    /// comments) is joined with the rest.
    fn with_header_in_first_block(self) -> Self {
        if self.blocks.len() > 1 && crate::tabular::content_lines(self.first()).next().is_none() {
            Self::from_string(self.blocks.concat())
        } else {
            self
        }
    }

    /// Reads `reader` to its end in blocks of whole lines; `name` names it in errors.
    fn read_blocks(reader: impl std::io::Read, name: &str) -> Result<Self, CliError> {
        let mut blocks = Vec::new();
        let fresh = |len: usize| vec![0_u8; len];
        read_blocks_into(reader, name, &fresh, &mut |block| {
            blocks.push(block);
            true
        })?;
        Ok(Self {
            blocks,
            mapped: None,
        })
    }
}

/// Reads `reader` to its end in blocks of about [`BLOCK_BYTES`] of whole lines (only the last
/// may end without a line end) and hands each to `sink`, which returns `false` to stop early;
/// `name` names the input in errors (a read error, or a line that is not UTF-8). `buffer_of`
/// gives a zeroed buffer of the length asked (fresh, or one handed back by the consumer).
fn read_blocks_into(
    mut reader: impl std::io::Read,
    name: &str,
    buffer_of: &dyn Fn(usize) -> Vec<u8>,
    sink: &mut dyn FnMut(String) -> bool,
) -> Result<(), CliError> {
    let failed = |e: std::io::Error| CliError::BadInput(format!("{name}: cannot read: {e}"));
    // Line ends in the blocks so far (for the line of a UTF-8 error).
    let mut lines_before = 0;
    let mut buffer = buffer_of(BLOCK_BYTES);
    let mut len = 0;
    loop {
        let n = loop {
            match reader.read(&mut buffer[len..]) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(failed(e)),
            }
        };
        len += n;
        let end = n == 0;
        if !end && len < buffer.len() {
            continue;
        }
        // Cut after the last line end; the rest starts the next block. A full buffer
        // without a line end (a line longer than a block) grows until one comes.
        let cut = if end {
            len
        } else if let Some(p) = memchr::memrchr(b'\n', &buffer[..len]) {
            p + 1
        } else {
            buffer.resize(buffer.len() + BLOCK_BYTES, 0);
            continue;
        };
        let rest = len - cut;
        let mut next = buffer_of(BLOCK_BYTES.max(2 * rest));
        next[..rest].copy_from_slice(&buffer[cut..len]);
        buffer.truncate(cut);
        if !buffer.is_empty() {
            let block = String::from_utf8(buffer).map_err(|e| {
                not_utf8(
                    name,
                    lines_before,
                    e.as_bytes(),
                    e.utf8_error().valid_up_to(),
                )
            })?;
            lines_before += memchr::memchr_iter(b'\n', block.as_bytes()).count();
            if !sink(block) {
                return Ok(());
            }
        }
        buffer = next;
        len = rest;
        if end {
            return Ok(());
        }
    }
}

/// The error for `bytes` of input `name` that are UTF-8 up to `valid_up_to` only, naming the
/// line of the first bad byte (`lines_before` lines of the input precede `bytes`).
fn not_utf8(name: &str, lines_before: usize, bytes: &[u8], valid_up_to: usize) -> CliError {
    let head = bytes.get(..valid_up_to).unwrap_or(bytes);
    let line = lines_before + memchr::memchr_iter(b'\n', head).count() + 1;
    CliError::BadInput(format!("{name}: line {line}: not valid UTF-8"))
}

/// Standard input read on a thread of its own in blocks of whole lines and handed over as
/// they arrive, so that a command can parse one block while the next is read (and the
/// command before the pipe is never held up by it). The checks of [`read_input`] apply: an
/// empty input is an error from [`Self::first`], an input cut off in the middle of a line
/// the last item of the iteration.
pub struct StdinBlocks {
    blocks: std::sync::mpsc::Receiver<Result<String, CliError>>,
    /// Blocks the consumer has parsed and handed back, for the reader to fill again.
    spare: SpareBuffers,
    /// Line ends seen so far.
    lines: usize,
    /// Whether the last block seen ended with a line end.
    ends_line: bool,
    /// Whether the end was reached (and checked).
    done: bool,
    /// An error met while gathering a batch, given by the next call.
    stashed: Option<CliError>,
}

/// Gives the pipe on file descriptor `fd`, if it is one, a buffer of 1 MiB (Linux's default
/// upper limit for unprivileged processes) instead of 64 KiB: a writer and a reader at its two
/// ends then hand over about a block at a time instead of waking each other every 64 KiB.
/// Anything else (a file, a terminal, another system) is left as it is.
pub fn widen_pipe(fd: i32) {
    #[cfg(target_os = "linux")]
    // SAFETY: `fcntl(F_SETPIPE_SZ)` takes an integer and touches no memory of ours; on a
    // descriptor that is not a pipe it fails, and the failure is ignored.
    unsafe {
        libc::fcntl(fd, libc::F_SETPIPE_SZ, 1 << 20);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = fd;
}

/// Buffers of parsed blocks, handed back by the consumer of [`StdinBlocks`] and filled again
/// by its reader: memory already faulted in, where a fresh 1 MiB buffer per block costs the
/// zeroing of its pages (on this kind of machine the largest cost of reading a pipe).
#[derive(Debug, Clone, Default)]
pub struct SpareBuffers(std::sync::Arc<std::sync::Mutex<Vec<Vec<u8>>>>);

impl SpareBuffers {
    /// At most this many buffers are kept (beyond it, handed-back blocks are freed).
    const KEPT: usize = STDIN_BLOCKS_AHEAD + 8;

    /// Hands the blocks of a parsed batch back.
    pub fn give_back(&self, blocks: Vec<String>) {
        if let Ok(mut spare) = self.0.lock() {
            for block in blocks {
                if spare.len() < Self::KEPT {
                    spare.push(block.into_bytes());
                }
            }
        }
    }

    /// A zeroed buffer of `len` bytes: a handed-back one when there is one.
    fn take(&self, len: usize) -> Vec<u8> {
        let reused = self.0.lock().ok().and_then(|mut spare| spare.pop());
        match reused {
            Some(mut buffer) => {
                buffer.clear();
                buffer.resize(len, 0);
                buffer
            }
            None => vec![0_u8; len],
        }
    }
}

/// Blocks standard input may be ahead of the parser (bounds the memory held, 8 MiB).
const STDIN_BLOCKS_AHEAD: usize = 8;

impl StdinBlocks {
    /// Starts reading standard input.
    pub fn start() -> Self {
        let (send, blocks) = std::sync::mpsc::sync_channel(STDIN_BLOCKS_AHEAD);
        widen_pipe(libc::STDIN_FILENO);
        let spare = SpareBuffers::default();
        let buffers = spare.clone();
        std::thread::spawn(move || {
            let stdin = std::io::stdin().lock();
            let buffer_of = |len: usize| buffers.take(len);
            let result = read_blocks_into(stdin, STDIN_NAME, &buffer_of, &mut |block| {
                send.send(Ok(block)).is_ok()
            });
            if let Err(e) = result {
                let _ = send.send(Err(e));
            }
        });
        Self {
            blocks,
            spare,
            lines: 0,
            ends_line: true,
            done: false,
            stashed: None,
        }
    }

    /// Where the consumer hands parsed blocks back (see [`SpareBuffers`]).
    pub fn spare(&self) -> SpareBuffers {
        self.spare.clone()
    }

    /// The first block holding a line of content (blocks of only comments before it are
    /// joined to it), or the empty-input error.
    pub fn first(&mut self) -> Result<String, CliError> {
        let mut first = String::new();
        while crate::tabular::content_lines(&first).next().is_none() {
            match self.next() {
                Some(block) => first.push_str(&block?),
                None => {
                    return Err(CliError::BadInput(format!(
                        "{STDIN_NAME}: empty input, expected a CSV header line (did the command before the pipe fail?)"
                    )));
                }
            }
        }
        Ok(first)
    }
}

impl StdinBlocks {
    /// The bookkeeping of one item received (`None`: the sender is gone, the input ended).
    fn take(
        &mut self,
        received: Option<Result<String, CliError>>,
    ) -> Option<Result<String, CliError>> {
        if self.done {
            return None;
        }
        match received {
            Some(Ok(block)) => {
                self.lines += memchr::memchr_iter(b'\n', block.as_bytes()).count();
                self.ends_line = block.ends_with('\n');
                Some(Ok(block))
            }
            Some(Err(e)) => {
                self.done = true;
                Some(Err(e))
            }
            None => {
                self.done = true;
                (!self.ends_line).then(|| {
                    Err(CliError::BadInput(format!(
                        "{STDIN_NAME}: line {}: the input ends in the middle of a line (no end of line): it was cut off (did the command before the pipe fail?)",
                        self.lines + 1
                    )))
                })
            }
        }
    }

    /// The next block and every further one already read (at most [`STDIN_BLOCKS_AHEAD`]),
    /// waiting only for the first: a batch to parse in parallel. An error comes alone, after
    /// the blocks before it.
    pub fn next_batch(&mut self) -> Option<Result<Vec<String>, CliError>> {
        if let Some(e) = self.stashed.take() {
            return Some(Err(e));
        }
        let first = match self.next()? {
            Ok(block) => block,
            Err(e) => return Some(Err(e)),
        };
        let mut batch = vec![first];
        while batch.len() < STDIN_BLOCKS_AHEAD {
            let received = match self.blocks.try_recv() {
                Ok(item) => Some(item),
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => None,
            };
            let ended = received.is_none();
            match self.take(received) {
                Some(Ok(block)) => batch.push(block),
                Some(Err(e)) => {
                    self.stashed = Some(e);
                    break;
                }
                None => break,
            }
            if ended {
                break;
            }
        }
        Some(Ok(batch))
    }
}

impl Iterator for StdinBlocks {
    type Item = Result<String, CliError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(e) = self.stashed.take() {
            return Some(Err(e));
        }
        let received = self.blocks.recv().ok();
        self.take(received)
    }
}

/// Reads a whole input as [`Text`]: a file or standard input (`-`) in blocks of whole lines,
/// with the checks of [`read_input`] for standard input.
pub fn read_text(path: &Path) -> Result<Text, CliError> {
    if !is_stdin(path) {
        // A regular file is mapped; another (a named pipe, a device) is read in blocks too:
        // one string of the whole file would be fresh memory the size of the file, zeroed
        // and then copied into.
        let name = path.display().to_string();
        let file = std::fs::File::open(path)
            .map_err(|e| CliError::BadInput(format!("{name}: cannot read: {e}")))?;
        if let Some(mapped) = Mapped::of(&file) {
            return Text::from_mapped(mapped, &name);
        }
        let mut text = Text::read_blocks(file, &name)?.with_header_in_first_block();
        if text.blocks.is_empty() {
            text.blocks.push(String::new());
        }
        return Ok(text);
    }
    let text = Text::read_blocks(std::io::stdin().lock(), STDIN_NAME)?.with_header_in_first_block();
    if text.blocks.iter().all(|b| b.trim().is_empty()) {
        return Err(CliError::BadInput(format!(
            "{STDIN_NAME}: empty input, expected a CSV header line (did the command before the pipe fail?)"
        )));
    }
    if text.blocks.last().is_some_and(|b| !b.ends_with('\n')) {
        let line: usize = text.blocks.iter().map(|b| b.lines().count()).sum();
        return Err(CliError::BadInput(format!(
            "{STDIN_NAME}: line {line}: the input ends in the middle of a line (no end of line): it was cut off (did the command before the pipe fail?)"
        )));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mapped_file_is_one_block_and_a_bad_byte_is_named_by_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(&path, "a,b\n1,2\n").unwrap();
        let text = read_text(&path).unwrap();
        assert_eq!(text.segments(), vec!["a,b\n1,2\n"]);
        assert_eq!(text.first(), "a,b\n1,2\n");
        std::fs::write(&path, b"a,b\n1,2\n3,\xff\n").unwrap();
        let e = read_text(&path).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("{}: line 3: not valid UTF-8", path.display())
        );
    }

    /// A reader that hands over at most `step` bytes per read, as a pipe does.
    struct Trickle<'a> {
        data: &'a [u8],
        step: usize,
    }

    impl std::io::Read for Trickle<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = self.step.min(buf.len()).min(self.data.len());
            buf[..n].copy_from_slice(&self.data[..n]);
            self.data = &self.data[n..];
            Ok(n)
        }
    }

    #[test]
    fn handed_back_buffers_are_reused_zeroed_and_bounded() {
        let spare = SpareBuffers::default();
        let fresh = spare.take(16);
        assert_eq!(fresh, vec![0; 16]);
        spare.give_back(vec!["abc\n".repeat(100)]);
        let address = spare.0.lock().unwrap()[0].as_ptr();
        let reused = spare.take(64);
        assert_eq!(reused.as_ptr(), address, "the handed-back buffer");
        assert_eq!(reused, vec![0; 64], "zeroed to the length asked");
        spare.give_back(vec![String::from("x"); SpareBuffers::KEPT + 5]);
        assert_eq!(spare.0.lock().unwrap().len(), SpareBuffers::KEPT);
        // Blocks read through handed-back buffers are the same blocks.
        let text: String = (0..50_000).map(|k| format!("{k},{}\n", k * 3)).collect();
        let buffer_of = |len: usize| spare.take(len);
        let mut blocks = Vec::new();
        let trickle = Trickle {
            data: text.as_bytes(),
            step: 4096,
        };
        read_blocks_into(trickle, "-", &buffer_of, &mut |b| {
            blocks.push(b);
            true
        })
        .unwrap();
        assert_eq!(blocks.concat(), text);
        assert!(blocks.iter().all(|b| b.ends_with('\n')));
    }

    #[test]
    fn standard_input_is_read_in_blocks_of_whole_lines() {
        let mut text = String::new();
        for k in 0..200_000 {
            text.push_str(&format!("{k},{}\n", k * 7));
        }
        // A line longer than a block, and a last line without its end.
        text.push_str(&"x".repeat(3 * BLOCK_BYTES));
        text.push_str("\nlast");
        let reader = Trickle {
            data: text.as_bytes(),
            step: 65_536,
        };
        let read = Text::read_blocks(reader, "t").unwrap();
        assert!(read.blocks.len() > 3, "{} blocks", read.blocks.len());
        assert!(read.blocks.concat() == text);
        let (last, others) = read.blocks.split_last().unwrap();
        assert!(others.iter().all(|b| b.ends_with('\n')));
        // The long line grew its block up to its end; the last block holds what followed.
        assert!(last.ends_with("x\nlast"));
        assert!(Text::read_blocks(&b""[..], "t").unwrap().blocks.is_empty());
        let e = Text::read_blocks(&b"a\n\xff\n"[..], "t").unwrap_err();
        assert_eq!(e.to_string(), "t: line 2: not valid UTF-8");
        // The line counts the line ends of the blocks before.
        let mut late = text.into_bytes();
        late.extend_from_slice(b"\n\xff\n");
        let e = Text::read_blocks(&late[..], "t").unwrap_err();
        assert_eq!(e.to_string(), "t: line 200003: not valid UTF-8");
    }
}
