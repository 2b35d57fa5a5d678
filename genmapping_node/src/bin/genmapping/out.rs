//! Writing the tools' outputs without leaving half-written files behind.

use std::path::Path;

use anyhow::{Context, Result};

/// Writes a PNG (`Rgb8` or `L8`) by way of a temporary file in the same folder, then renames
/// it, so an interrupted run never leaves a truncated picture under the final name.
pub fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    color: image::ExtendedColorType,
    data: &[u8],
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let tmp = tempfile::Builder::new()
        .prefix(".genmapping-")
        .suffix(".png.tmp")
        .tempfile_in(dir)
        .with_context(|| format!("creating a temporary file in {}", dir.display()))?;
    image::save_buffer_with_format(
        tmp.path(),
        data,
        width as u32,
        height as u32,
        color,
        image::ImageFormat::Png,
    )
    .with_context(|| format!("encoding {}", path.display()))?;
    // Temporary files are created private; the result is an ordinary file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o644))
            .with_context(|| format!("setting permissions of {}", path.display()))?;
    }
    tmp.persist(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
