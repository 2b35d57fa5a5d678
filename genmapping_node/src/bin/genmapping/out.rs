//! Writing the tools' outputs without leaving half-written files behind.

use std::io::Cursor;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// Refuses an existing `path` unless `force`: no tool replaces a file the user has silently.
pub fn refuse_existing(path: &Path, force: bool) -> Result<()> {
    if !force && (path.exists() || path.is_symlink()) {
        bail!("{} exists: pass --force to replace it", path.display());
    }
    Ok(())
}

/// Writes a PNG (`Rgb8` or `L8`), creating its folder, by way of a temporary file and a rename,
/// so an interrupted run never leaves a truncated picture under the final name.
pub fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    color: image::ExtendedColorType,
    data: &[u8],
) -> Result<()> {
    let mut png = Vec::new();
    image::write_buffer_with_format(
        &mut Cursor::new(&mut png),
        data,
        width as u32,
        height as u32,
        color,
        image::ImageFormat::Png,
    )
    .with_context(|| format!("encoding {}", path.display()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    genmapping::atomic::write_atomic(path, &png)
        .with_context(|| format!("writing {}", path.display()))
}
