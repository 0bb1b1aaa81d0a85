//! The C header and the Python module describe the Rust payloads byte for byte: every struct's
//! size and every field's offset agree (C compiled with the system's cc; Python via ctypes).

use placed_client::{Counters, DetBox, Detections, FrameHeader, Localisation, Stats};
use std::collections::BTreeMap;
use std::mem::{offset_of, size_of};
use std::path::Path;
use std::process::Command;

type Layout = BTreeMap<String, (usize, BTreeMap<String, usize>)>;

/// Size and field offsets of `$t`; a field of a nested struct is named `outer.inner`.
macro_rules! layout_of {
    ($map:ident, $name:literal, $t:ty, [$($($f:ident).+),* $(,)?]) => {{
        let mut fields = BTreeMap::new();
        $( fields.insert([$(stringify!($f)),+].join("."), offset_of!($t, $($f).+)); )*
        $map.insert($name.to_string(), (size_of::<$t>(), fields));
    }};
}

fn rust_layout() -> Layout {
    let mut m = Layout::new();
    layout_of!(
        m,
        "FrameHeader",
        FrameHeader,
        [
            version,
            pixel_format,
            width,
            height,
            stride,
            reserved,
            sequence,
            timestamp_ns,
            frame_id
        ]
    );
    layout_of!(
        m,
        "Localisation",
        Localisation,
        [
            version,
            state,
            sequence,
            timestamp_ns,
            map_frame,
            x,
            y,
            yaw,
            has_pose,
            confidence
        ]
    );
    layout_of!(m, "DetBox", DetBox, [x, y, w, h, score]);
    layout_of!(
        m,
        "Detections",
        Detections,
        [
            version,
            status,
            frame_sequence,
            frame_timestamp_ns,
            frame_id,
            localisation_sequence,
            model_frame,
            model_index,
            flags,
            received_ns,
            published_ns,
            lookup_ns,
            pyramid_ns,
            score_ns,
            nms_ns,
            frames_dropped,
            n_boxes,
            reserved,
            boxes
        ]
    );
    layout_of!(
        m,
        "Counters",
        Counters,
        [
            frames_in,
            frames_out,
            frames_dropped,
            frames_rejected,
            loc_events,
            loc_out_of_order,
            loc_unknown,
            loc_lost,
            loc_rejected,
            model_hits,
            model_misses,
            model_swaps,
            model_prefetches,
            model_errors,
            fallback_frames
        ]
    );
    layout_of!(
        m,
        "Stats",
        Stats,
        [
            version,
            lru_models,
            sequence,
            timestamp_ns,
            uptime_ns,
            counters,
            counters.frames_in,
            counters.frames_out,
            counters.frames_dropped,
            counters.frames_rejected,
            counters.loc_events,
            counters.loc_out_of_order,
            counters.loc_unknown,
            counters.loc_lost,
            counters.loc_rejected,
            counters.model_hits,
            counters.model_misses,
            counters.model_swaps,
            counters.model_prefetches,
            counters.model_errors,
            counters.fallback_frames,
            daemon_p50_ns,
            daemon_p99_ns,
            daemon_max_ns,
            e2e_p50_ns,
            e2e_p99_ns,
            e2e_max_ns,
            lru_bytes
        ]
    );
    m
}

fn parse(text: &str) -> Layout {
    // Lines: `struct size` and `struct.field offset`.
    let mut m = Layout::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let (k, v) = line.split_once(' ').unwrap();
        let v: usize = v.trim().parse().unwrap();
        match k.split_once('.') {
            Some((s, f)) => {
                m.entry(s.to_string())
                    .or_default()
                    .1
                    .insert(f.to_string(), v);
            }
            None => m.entry(k.to_string()).or_default().0 = v,
        }
    }
    m
}

#[test]
fn c_header_matches_rust() {
    let rust = rust_layout();
    let dir = tempfile::tempdir().unwrap();
    let mut c = String::from(
        "#include <stdio.h>\n#include <stddef.h>\n#include \"placed.h\"\nint main(void){\n",
    );
    for (s, (_, fields)) in &rust {
        c.push_str(&format!("printf(\"{s} %zu\\n\", sizeof(placed_{s}));\n"));
        for f in fields.keys() {
            c.push_str(&format!(
                "printf(\"{s}.{f} %zu\\n\", offsetof(placed_{s}, {f}));\n"
            ));
        }
    }
    c.push_str("return 0;}\n");
    let src = dir.path().join("layout.c");
    std::fs::write(&src, c).unwrap();
    let exe = dir.path().join("layout");
    let inc = Path::new(env!("CARGO_MANIFEST_DIR")).join("include");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let o = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Werror", "-I"])
        .arg(&inc)
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .expect("a C compiler (cc) to check include/placed.h");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = Command::new(&exe).output().unwrap();
    assert_eq!(parse(&String::from_utf8_lossy(&out.stdout)), rust);
    // And it compiles as C++ too (static_assert branch).
    let cpp = dir.path().join("layout.cpp");
    std::fs::write(
        &cpp,
        "#include \"placed.h\"\nint main(){return sizeof(placed_Detections) > 0 ? 0 : 1;}\n",
    )
    .unwrap();
    // Without a C++ compiler this part skips, reported (a failure under CI).
    if placed_testkit::require(
        placed_testkit::command_succeeds("c++", &["--version"]),
        "no C++ compiler `c++` for the header's C++ check",
        "apt-get install g++",
    ) {
        let o = Command::new("c++")
            .args(["-std=c++17", "-Wall", "-Werror", "-I"])
            .arg(&inc)
            .arg(&cpp)
            .arg("-o")
            .arg(dir.path().join("layoutpp"))
            .output()
            .expect("run c++");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn python_module_matches_rust() {
    let rust = rust_layout();
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("python");
    let script = "import sys; sys.path.insert(0, sys.argv[1]); import placed_client as p\n\
                  for s,(n,f) in p.layout().items():\n    print(s, n)\n    [print(f'{s}.{k}', v) for k,v in f.items()]\n";
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&py)
        .output()
        .expect("python3 to check python/placed_client.py");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(parse(&String::from_utf8_lossy(&o.stdout)), rust);
}
