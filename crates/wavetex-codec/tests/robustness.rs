//! Bad input: truncations at 64 evenly spaced lengths and 1,000 seeded single-bit flips, on a
//! container holding real coder streams and on each decoder directly. Every case must be an
//! error or a valid decode; none may panic. Files in `tests/regression/` are fed to every decoder.

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_codec::coeff::CoeffCoder;
use wavetex_codec::container::Container;
use wavetex_codec::image::{ImageCodec, ImageParams};
use wavetex_codec::mesh::{decode_mesh, encode_mesh, MeshParams};
use wavetex_codec::CodecError;

const RES_SHAPE: [usize; 3] = [12, 8, 8];
const RES_BLOCKS: usize = 40;
const PARM_BLOCKS: usize = 30;

struct Streams {
    coder: CoeffCoder,
    image: ImageCodec,
    resd: Vec<u8>,
    parm: Vec<u8>,
    mesh: Vec<u8>,
    file: Vec<u8>,
}

fn image_params() -> ImageParams {
    ImageParams {
        wavelet: "db2".into(),
        block_shape: vec![8, 8],
        levels: vec![2, 2],
        channels: 3,
    }
}

fn streams() -> Streams {
    let bands = common::band_map_3d(&RES_SHAPE, &[2, 3, 3]);
    let coder = CoeffCoder::new(&RES_SHAPE, &bands).unwrap();
    let q = common::sparse_blocks(9, RES_BLOCKS, &bands, 0.05);
    let resd = coder.encode(&q).unwrap();
    let image = ImageCodec::new(&image_params()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let vals: Vec<f32> = (0..PARM_BLOCKS * 3 * 64)
        .map(|_| rng.random_range(0.0..1.0f32))
        .collect();
    let parm = image.encode(&vals, &[0.05, 0.02, 0.1]).unwrap();
    let (v, f) = common::spot_mesh().unwrap_or_else(|| common::grid_mesh(30));
    let mesh = encode_mesh(&v, &f, &MeshParams::default()).unwrap().bytes;
    let meta = serde_json::json!({
        "residual": {"blocks": RES_BLOCKS, "shape": RES_SHAPE},
        "parameters": {"blocks": PARM_BLOCKS},
    });
    let mut c = Container::with_meta(&meta).unwrap();
    c.push(*b"MESH", mesh.clone());
    c.push(*b"PARM", parm.clone());
    c.push(*b"RESD", resd.clone());
    let file = c.to_bytes().unwrap();
    Streams {
        coder,
        image,
        resd,
        parm,
        mesh,
        file,
    }
}

/// Full decode of a file: container, then every section with its decoder.
fn decode_file(s: &Streams, bytes: &[u8]) -> Result<(), CodecError> {
    let c = Container::from_bytes(bytes)?;
    let meta = c.meta()?;
    let nb = meta["residual"]["blocks"]
        .as_u64()
        .ok_or_else(|| CodecError::Corrupt {
            what: "META".into(),
        })?;
    let np = meta["parameters"]["blocks"]
        .as_u64()
        .ok_or_else(|| CodecError::Corrupt {
            what: "META".into(),
        })?;
    let r = s.coder.decode(c.require(b"RESD")?, nb as usize)?;
    assert_eq!(r.len(), nb as usize * s.coder.block_len());
    let p = s.image.decode(c.require(b"PARM")?, np as usize)?;
    assert_eq!(p.len(), np as usize * 3 * 64);
    let m = decode_mesh(c.require(b"MESH")?)?;
    assert!(m
        .triangles
        .iter()
        .flatten()
        .all(|&i| (i as usize) < m.positions.len()));
    Ok(())
}

/// Each decoder on raw bytes: any result but a panic; valid decodes have the requested size.
fn decode_each(s: &Streams, bytes: &[u8]) {
    if let Ok(v) = s.coder.decode(bytes, RES_BLOCKS) {
        assert_eq!(v.len(), RES_BLOCKS * s.coder.block_len());
    }
    if let Ok(v) = s.image.decode(bytes, PARM_BLOCKS) {
        assert_eq!(v.len(), PARM_BLOCKS * 3 * 64);
    }
    if let Ok(m) = decode_mesh(bytes) {
        assert!(m
            .triangles
            .iter()
            .flatten()
            .all(|&i| (i as usize) < m.positions.len()));
    }
    let _ = Container::from_bytes(bytes);
}

fn truncations(data: &[u8]) -> impl Iterator<Item = &[u8]> {
    (0..64).map(move |i| &data[..data.len() * i / 64])
}

fn flips(data: &[u8], seed: u64) -> impl Iterator<Item = Vec<u8>> + '_ {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..1000).map(move |_| {
        let mut d = data.to_vec();
        let bit = rng.random_range(0..d.len() * 8);
        d[bit / 8] ^= 1 << (bit % 8);
        d
    })
}

#[test]
fn valid_file_decodes() {
    let s = streams();
    decode_file(&s, &s.file).unwrap();
}

#[test]
fn truncated_container_is_an_error() {
    let s = streams();
    for t in truncations(&s.file) {
        assert!(
            decode_file(&s, t).is_err(),
            "truncated to {} bytes decoded",
            t.len()
        );
    }
}

#[test]
fn bit_flipped_container_is_an_error() {
    // Every single-bit flip is caught by the header CRC or a section CRC.
    let s = streams();
    for (i, d) in flips(&s.file, 1).enumerate() {
        assert!(decode_file(&s, &d).is_err(), "flip {i} decoded");
    }
}

#[test]
fn decoders_survive_truncation_and_flips() {
    let s = streams();
    for stream in [&s.resd, &s.parm, &s.mesh] {
        for t in truncations(stream) {
            decode_each(&s, t);
        }
        for d in flips(stream, 3) {
            decode_each(&s, &d);
        }
    }
}

#[test]
fn sizes_not_justified_by_input_are_refused() {
    let s = streams();
    // 10 M blocks from 4 bytes.
    assert!(matches!(
        s.coder.decode(&[0, 0, 0, 0], 10_000_000),
        Err(CodecError::Limits { .. })
    ));
    // A container declaring 1000 sections in a 40-byte file.
    let mut f = b"WTEX\x01\x00\x00\x00".to_vec();
    f.extend_from_slice(&1000u32.to_le_bytes());
    f.resize(40, 0);
    assert!(matches!(
        Container::from_bytes(&f),
        Err(CodecError::Truncated { .. })
    ));
    // A mesh header declaring 60 M vertices with a tiny body.
    let mut m = s.mesh.clone();
    m[2..6].copy_from_slice(&60_000_000u32.to_le_bytes());
    assert!(matches!(decode_mesh(&m), Err(CodecError::Limits { .. })));
    // Section pointing past the end of the file (table CRC recomputed so the bounds check fires).
    let mut c = s.file.clone();
    c[12 + 24 + 12..12 + 24 + 20].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let table_end = 12 + 24 * 4;
    let crc = crc32fast::hash(&c[..table_end]);
    c[table_end..table_end + 4].copy_from_slice(&crc.to_le_bytes());
    assert!(matches!(
        Container::from_bytes(&c),
        Err(CodecError::Truncated { .. })
    ));
}

#[test]
fn regression_inputs() {
    let s = streams();
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/regression"));
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "bin") {
            decode_each(&s, &std::fs::read(&p).unwrap());
            n += 1;
        }
    }
    println!("{n} regression inputs");
}
