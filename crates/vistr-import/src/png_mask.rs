//! The size of a mask PNG: a recording has no manifest to say it, so the first mask does.

use std::path::Path;

use vistr_data::DataError;

/// The height and width a PNG's header gives.
///
/// # Errors
/// Bytes that are not a PNG, naming `path`.
pub fn png_size(path: &Path, bytes: &[u8]) -> Result<(usize, usize), DataError> {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let reader =
        decoder.read_info().map_err(|e| DataError::Png { path: path.to_path_buf(), message: e.to_string() })?;
    let info = reader.info();
    Ok((info.height as usize, info.width as usize))
}
