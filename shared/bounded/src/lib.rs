//! Every file the chair reads whole is read through here (issue 35): a
//! regular file up to a stated size, or an error that says why not. A
//! torque profile whose path was a character device read without end (8.4
//! GB in 20 s); a fifo blocks forever; a folder gives an unhelpful OS error.

use std::io::Read;
use std::path::Path;

/// Configuration, scenario, trial, device and profile files: text a person
/// writes or a vendor ships. The largest shipped one is under 100 KiB.
pub const TEXT_MAX_BYTES: u64 = 64 << 20;

/// A drive log or a recording read whole: an hour at 1 kHz is about 0.6 GiB.
pub const LOG_MAX_BYTES: u64 = 4 << 30;

/// The whole of `path` if it is a regular file (or a link to one) of at
/// most `max_bytes`; otherwise why not, without the path (the caller names
/// it as the user gave it).
pub fn read(path: &Path, max_bytes: u64) -> Result<Vec<u8>, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    let kind = kind_of(&meta);
    if kind != "file" {
        return Err(format!("is {kind}, not a file"));
    }
    if meta.len() > max_bytes {
        return Err(format!(
            "is {}; a file here is read up to {}",
            size(meta.len()),
            size(max_bytes)
        ));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)
        .map_err(|e| e.to_string())?
        // A file that grows while it is read stops at the limit too.
        .take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > max_bytes {
        return Err(format!("grew past {} while it was read", size(max_bytes)));
    }
    Ok(bytes)
}

/// [`read`] as UTF-8 text.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String, String> {
    String::from_utf8(read(path, max_bytes)?)
        .map_err(|e| format!("is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()))
}

fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_file() {
        "file"
    } else if t.is_dir() {
        "a folder"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a fifo"
    } else if t.is_socket() {
        "a socket"
    } else {
        "a special file"
    }
}

fn size(bytes: u64) -> String {
    match bytes {
        b if b >= 1 << 30 => format!("{:.1} GiB", b as f64 / f64::from(1u32 << 30)),
        b if b >= 1 << 20 => format!("{:.1} MiB", b as f64 / f64::from(1u32 << 20)),
        b if b >= 1 << 10 => format!("{:.1} KiB", b as f64 / f64::from(1u32 << 10)),
        b => format!("{b} bytes"),
    }
}

/// Cell `column` of data row `row` of the CSV file `path` (both from 0;
/// the message counts from 1, the header being row 1) as a finite number,
/// or what is wrong with it: a cell missing, not a number, not finite.
pub fn finite_cell(
    path: &Path,
    row: usize,
    column: usize,
    cell: Option<&str>,
) -> Result<f64, String> {
    let (row, column) = (row + 2, column + 1);
    let cell = cell.ok_or_else(|| format!("{} row {row}: no column {column}", path.display()))?;
    let at = format!("{} row {row} column {column}", path.display());
    let v: f64 = cell
        .trim()
        .parse()
        .map_err(|e| format!("{at}: {cell:?}: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{at}: not finite"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_files_and_folders_are_refused_without_reading_them() {
        let e = read(Path::new("/dev/zero"), TEXT_MAX_BYTES).unwrap_err();
        assert_eq!(e, "is a character device, not a file");
        let e = read(Path::new("/tmp"), TEXT_MAX_BYTES).unwrap_err();
        assert_eq!(e, "is a folder, not a file");
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let status = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(status.success());
        // Opened, a fifo with no writer blocks: it must not be opened.
        assert_eq!(read(&fifo, 10).unwrap_err(), "is a fifo, not a file");
        let e = read(&dir.path().join("none"), 10).unwrap_err();
        assert!(e.contains("No such file"), "{e}");
    }

    #[test]
    fn a_file_past_the_limit_is_refused_with_the_limit_and_one_within_read() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("f");
        std::fs::write(&f, vec![b'a'; 3000]).unwrap();
        assert_eq!(
            read(&f, 2048).unwrap_err(),
            "is 2.9 KiB; a file here is read up to 2.0 KiB"
        );
        assert_eq!(read_text(&f, 3000).unwrap().len(), 3000);
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(read_text(&f, 10).unwrap_err().contains("not UTF-8"));
    }

    #[test]
    fn a_cell_is_a_finite_number_or_says_where_it_is_not() {
        let p = Path::new("run.csv");
        assert_eq!(finite_cell(p, 0, 1, Some(" 2.5 ")), Ok(2.5));
        assert_eq!(
            finite_cell(p, 3, 2, None).unwrap_err(),
            "run.csv row 5: no column 3"
        );
        let e = finite_cell(p, 0, 0, Some("x")).unwrap_err();
        assert!(e.starts_with("run.csv row 2 column 1: \"x\": "), "{e}");
        assert_eq!(
            finite_cell(p, 0, 0, Some("inf")).unwrap_err(),
            "run.csv row 2 column 1: not finite"
        );
    }
}
