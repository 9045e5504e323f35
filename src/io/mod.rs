//! Files in and out of a run directory.
//!
//! * [`atomic`]: whole-file writes through a temporary sibling, fsync and rename;
//! * [`vti`]: VTK XML ImageData snapshots, the lattice as a uniform grid (write, and read back
//!   with vtkio); [`read_snapshot`] reads any snapshot format by its extension;
//! * [`vtu`]: VTK XML UnstructuredGrid snapshots, one vertex per particle, which runs wrote before
//!   the `.vti` (still read; ParaView's Contour finds nothing on them);
//! * [`vtk`]: what the two share; `xml`: the element walk of the XML files checked by hand;
//! * [`vtp`]: VTK XML PolyData triangle meshes (the isosurfaces of `sphch figures`), and particle
//!   snapshots of vertex cells for scenes whose particles are not a lattice;
//! * [`pvd`]: the ParaView collection listing the snapshots (written by hand, parsed with quick-xml);
//! * [`csv`]: the append-only time series writer, and a reader that names file and line;
//! * [`rundir`]: the one reader of a run directory, used by `analyze`, `figures`, `compare` and
//!   `resume`: the resolved scene, the collection, snapshots checked against (`.vti`) or placed
//!   on (`.vtu`, by particle position) the scene's lattice, the time series and study CSVs.
//!
//! Writers report [`OutputError::Io`] / [`OutputError::Invalid`] / [`OutputError::Vtk`] (exit code
//! 1); anything read back that is missing, malformed, truncated or foreign is
//! [`OutputError::Malformed`], which names the file and, for a text file, the line, and maps to
//! [`crate::error::Error::BadInput`] (exit code 2).

pub mod atomic;
pub mod csv;
pub mod pvd;
pub mod rundir;
pub mod vti;
pub mod vtk;
pub mod vtp;
pub mod vtu;
mod xml;

pub(crate) use atomic::write_atomic;
pub(crate) use csv::truncate_csv_rows;
pub use csv::{CsvTable, CsvWriter};
pub use pvd::PvdCollection;
pub use rundir::{Lattice2d, RunDir, Snapshot};
pub use vti::{read_snapshot, read_vti, write_vti, ImageGrid};
pub use vtk::PointData;
pub use vtp::{read_particles_vtp, write_particles_vtp, write_vtp, Particles, VectorData};
pub use vtu::{read_vtu, write_vtu};

use std::path::{Path, PathBuf};

/// Errors from the I/O module. Every message names the file involved.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// An I/O operation on `path` failed while writing.
    #[error("I/O error on {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// vtkio failed to write a VTK file (the message contains the path).
    #[error("VTK error: {0}")]
    Vtk(String),
    /// Bad arguments to a writer (wrong row length, bad column name, non-finite snapshot time).
    #[error("invalid data for {}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    /// A file read back is missing, unreadable, malformed, truncated or foreign: bad input.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(", line {l}")).unwrap_or_default())]
    Malformed {
        path: PathBuf,
        /// 1-based line of a text file, where known.
        line: Option<usize>,
        message: String,
    },
}

impl OutputError {
    /// True for the errors of input read back from disk (exit code 2).
    pub(crate) fn is_bad_input(&self) -> bool {
        matches!(self, OutputError::Malformed { .. })
    }
}

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> OutputError {
    OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> OutputError {
    OutputError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

pub(crate) fn malformed(
    path: &Path,
    line: Option<usize>,
    message: impl Into<String>,
) -> OutputError {
    OutputError::Malformed {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// Read a whole text file, as input: a missing or unreadable file, or one that is not UTF-8, is
/// [`OutputError::Malformed`].
pub(crate) fn read_text(path: &Path) -> Result<String, OutputError> {
    let bytes =
        std::fs::read(path).map_err(|e| malformed(path, None, format!("cannot read: {e}")))?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        malformed(path, Some(line), "not UTF-8 text")
    })
}
