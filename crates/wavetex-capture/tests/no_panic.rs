//! Property test: arbitrary bytes, and random single-character corruptions of a valid document, as
//! `capture.json` give an error (or a spec), never a panic.

use proptest::prelude::*;
use wavetex_capture::spec::parse_capture;

const VALID: &str = r#"{"format": "wavetex-capture/1", "mesh": "mesh.obj", "filtered_gain": [1.5, 1.3, 1.4],
 "views": [{"name": "a", "camera": {"width": 8, "height": 8, "fx": 10, "fy": 10, "cx": 3.5, "cy": 3.5,
 "world_to_camera": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]},
 "light": {"type": "directional", "direction": [0, 0, -1]}, "unfiltered": "u.png", "filtered": "f.png"}]}"#;

fn parse(text: &[u8]) -> Result<(), String> {
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let file = dir.path().join("capture.json");
    std::fs::write(&file, text).map_err(|e| e.to_string())?;
    match parse_capture(&file) {
        Ok(_) => Ok(()),
        Err(e) => {
            let msg = e.to_string();
            if msg.contains("capture.json") {
                Ok(())
            } else {
                Err(format!("message does not name the file: {msg}"))
            }
        }
    }
}

#[test]
fn valid_document_parses() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("capture.json");
    std::fs::write(&file, VALID).unwrap();
    let spec = parse_capture(&file).unwrap();
    assert_eq!(spec.views.len(), 1);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        prop_assert!(parse(&bytes).is_ok());
    }

    #[test]
    fn corrupted_documents_never_panic(pos in 0usize..VALID.len(), c in proptest::char::range(' ', '~')) {
        let mut text: Vec<u8> = VALID.as_bytes().to_vec();
        text[pos] = c as u8;
        prop_assert!(parse(&text).is_ok());
    }
}
