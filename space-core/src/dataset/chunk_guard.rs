//! The chunk guard: a check, ahead of the MCAP reader, that no record in an
//! uncompressed chunk runs past the end of its chunk (see [`ChunkGuard`]).

use mcap::records::op;

/// Walks the records inside uncompressed chunks as the file's bytes are fed
/// to the MCAP reader, and finds the first one that runs past the end of its
/// chunk's records. `mcap`'s `LinearReader` (0.26) trusts that length: its
/// count of the chunk's remaining bytes underflows, which panics where
/// overflow checks are on (debug and test builds) and misreads the following
/// records otherwise. The reader is fed only the bytes before such a record,
/// so it stops there with an error, after the episodes before it.
///
/// Only record headers are looked at; everything else is skipped by
/// arithmetic. Where the file's structure is broken in any other way the
/// guard stops checking and lets the MCAP reader report the damage.
#[derive(Debug, Default)]
pub(super) struct ChunkGuard {
    /// File offset of the next byte to scan.
    pos: u64,
    /// Bytes up to this offset are skipped.
    skip_to: u64,
    /// The header being read (possibly split between two reads), and how
    /// many of its bytes have been read.
    header: [u8; 32],
    have: usize,
    pub(super) at: GuardAt,
    /// File offset of the first record that overruns its chunk.
    pub(super) overrun: Option<u64>,
}

/// What the guard expects next.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) enum GuardAt {
    /// The 8 magic bytes.
    #[default]
    Magic,
    /// A record header (opcode, length) in the file.
    Record,
    /// The fixed part of a chunk header, in a chunk ending at `end`.
    ChunkHeader { end: u64 },
    /// The records length after the compression string.
    RecordsLen { end: u64, compressed: bool },
    /// A record header in an uncompressed chunk's records, which end at `records_end`.
    Inner { records_end: u64, end: u64 },
    /// Not checking (after the footer, or the file is broken otherwise).
    Done,
}

impl ChunkGuard {
    /// The number of bytes of `input` (which follows the bytes scanned so
    /// far) that may be fed: all of them, or `Some` of those before the first
    /// record that overruns its chunk.
    pub(super) fn scan(&mut self, mut input: &[u8]) -> Option<usize> {
        let start = self.pos;
        loop {
            if self.at == GuardAt::Done {
                return None;
            }
            if self.pos < self.skip_to {
                let n = (self.skip_to - self.pos).min(input.len() as u64);
                input = &input[n as usize..];
                self.pos += n;
                if self.pos < self.skip_to {
                    return None;
                }
            }
            let header_at = self.pos - self.have as u64;
            if let GuardAt::Inner { records_end, end } = self.at {
                let left = records_end - header_at;
                if left == 0 {
                    self.skip_to = end;
                    self.at = GuardAt::Record;
                    continue;
                }
                if left < 9 {
                    return Some(self.overrun_at(header_at, start));
                }
            }
            let need = match self.at {
                GuardAt::Magic => 8,
                GuardAt::Record | GuardAt::Inner { .. } => 9,
                GuardAt::ChunkHeader { .. } => 32,
                GuardAt::RecordsLen { .. } => 8,
                GuardAt::Done => return None,
            };
            let take = (need - self.have).min(input.len());
            self.header[self.have..self.have + take].copy_from_slice(&input[..take]);
            self.have += take;
            input = &input[take..];
            self.pos += take as u64;
            if self.have < need {
                return None;
            }
            self.have = 0;
            let h = self.header;
            let u64_at = |i: usize| u64::from_le_bytes(h[i..i + 8].try_into().unwrap_or([0; 8]));
            let here = self.pos;
            self.at = match self.at {
                GuardAt::Magic => GuardAt::Record,
                GuardAt::Record => {
                    let (opcode, len) = (h[0], u64_at(1));
                    match (opcode, here.checked_add(len)) {
                        (op::FOOTER, _) | (_, None) => GuardAt::Done,
                        (op::CHUNK, Some(end)) => GuardAt::ChunkHeader { end },
                        (_, Some(end)) => {
                            self.skip_to = end;
                            GuardAt::Record
                        }
                    }
                }
                GuardAt::ChunkHeader { end } => {
                    let compression = u64::from(u32::from_le_bytes([h[28], h[29], h[30], h[31]]));
                    if here.saturating_add(compression).saturating_add(8) > end {
                        GuardAt::Done
                    } else {
                        self.skip_to = here + compression;
                        GuardAt::RecordsLen {
                            end,
                            compressed: compression > 0,
                        }
                    }
                }
                GuardAt::RecordsLen { end, compressed } => {
                    let records_len = u64_at(0);
                    if records_len > end - here {
                        GuardAt::Done
                    } else if compressed {
                        // Decompression checks its own lengths.
                        self.skip_to = end;
                        GuardAt::Record
                    } else {
                        GuardAt::Inner {
                            records_end: here + records_len,
                            end,
                        }
                    }
                }
                GuardAt::Inner { records_end, end } => {
                    let len = u64_at(1);
                    if len > records_end - here {
                        return Some(self.overrun_at(header_at, start));
                    }
                    self.skip_to = here + len;
                    GuardAt::Inner { records_end, end }
                }
                GuardAt::Done => GuardAt::Done,
            };
        }
    }

    /// Records the overrun at file offset `at`; the bytes of this scan
    /// (which began at `start`) that may be fed.
    fn overrun_at(&mut self, at: u64, start: u64) -> usize {
        self.overrun = Some(at);
        self.at = GuardAt::Done;
        at.saturating_sub(start) as usize
    }
}
