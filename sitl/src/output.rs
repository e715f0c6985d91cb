//! What can go wrong writing the simulator's outputs (figures, CSV, the cave's PLY): one
//! error type naming the cause, for the library's writers (the binaries add the path).

use plotters::drawing::DrawingAreaErrorKind;

/// A figure, CSV or PLY that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Creating or writing the file failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// Drawing a figure failed (plotters' backend or layout).
    #[error("drawing: {0}")]
    Draw(String),
    /// The bundled font did not load, so no text can be drawn.
    #[error("the bundled font did not load")]
    Font,
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for OutputError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        OutputError::Draw(e.to_string())
    }
}
