//! The file under the MCAP writer: unbuffered (a finished chunk goes to the OS in one
//! `write`), counting its position so the writer never needs to seek.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};

/// A file written front to back. `Seek` answers position queries only: the MCAP writer is
/// set up (`disable_seeking`) to buffer each chunk and never rewind.
#[derive(Debug)]
pub(crate) struct FileSink {
    file: File,
    pos: u64,
    /// `flush` also syncs the data to the disk (fdatasync).
    sync: bool,
}

impl FileSink {
    pub(crate) fn new(file: File, sync: bool) -> FileSink {
        FileSink { file, pos: 0, sync }
    }

    /// Bytes written so far.
    pub(crate) fn position(&self) -> u64 {
        self.pos
    }

    /// Closes the file, syncing it to the disk first if so configured.
    pub(crate) fn close(self) -> io::Result<()> {
        if self.sync {
            self.file.sync_all()
        } else {
            Ok(())
        }
    }
}

impl Write for FileSink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.pos += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()?;
        if self.sync {
            self.file.sync_data()?;
        }
        Ok(())
    }
}

impl Seek for FileSink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match pos {
            SeekFrom::Current(0) | SeekFrom::End(0) => Ok(self.pos),
            SeekFrom::Start(p) if p == self.pos => Ok(self.pos),
            _ => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "the run log is append-only",
            )),
        }
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.pos)
    }
}
