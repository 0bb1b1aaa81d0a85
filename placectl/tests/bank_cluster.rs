//! The cluster manifests in `deploy/cluster/` run as they are written, so they cannot rot
//! against the CLI: the Slurm array script and its merge script are run with bash (as array
//! tasks 0 and 1 of K = 2), and the shell scripts of the Kubernetes Indexed Job and of its merge
//! Job are taken out of the YAML and run with sh (JOB_COMPLETION_INDEX = 0, 1), with `placectl`
//! on PATH being this build's binary and the settings pointing at a tiny synthetic route. Both
//! must produce the same bank as a single `placectl bank build`, and `bank verify` must pass.
//! The manifests' own settings are checked too: every variable a Kubernetes script uses is
//! defined in its Job's env, and K agrees with the array size and `completions`.

mod common;
use common::{generic_model, ok, placectl};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn cluster(name: &str) -> PathBuf {
    repo().join("deploy/cluster").join(name)
}

/// A directory holding `placectl` (a link to this build's binary), to put first on PATH.
fn bin_dir(d: &Path) -> PathBuf {
    let b = d.join("bin");
    std::fs::create_dir_all(&b).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_placectl"), b.join("placectl")).unwrap();
    b
}

fn path_with(bin: &Path) -> String {
    format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    )
}

/// The block scalars (`args: - |`) of a YAML document, dedented, in order.
fn yaml_scripts(doc: &str) -> Vec<String> {
    let lines: Vec<&str> = doc.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        if l.trim() != "args:" || lines.get(i + 1).map(|n| n.trim()) != Some("- |") {
            continue;
        }
        let dash = lines[i + 1].len() - lines[i + 1].trim_start().len();
        let body: Vec<&str> = lines[i + 2..]
            .iter()
            .take_while(|b| b.trim().is_empty() || b.len() - b.trim_start().len() > dash)
            .copied()
            .collect();
        let indent = body
            .iter()
            .filter(|b| !b.trim().is_empty())
            .map(|b| b.len() - b.trim_start().len())
            .min()
            .unwrap();
        let mut s = String::new();
        for b in body {
            s.push_str(b.get(indent..).unwrap_or(""));
            s.push('\n');
        }
        out.push(s);
    }
    out
}

/// The `- { name: X, value: Y }` env entries of a YAML document.
fn yaml_env(doc: &str) -> BTreeMap<String, String> {
    doc.lines()
        .filter_map(|l| {
            let l = l.trim().strip_prefix("- { name: ")?;
            let (name, rest) = l.split_once(", value: ")?;
            let v = rest.strip_suffix(" }")?.trim().trim_matches('"');
            Some((name.to_string(), v.to_string()))
        })
        .collect()
}

/// `$NAME` and `${NAME...}` references in a shell script (upper-case names only).
fn shell_vars(script: &str) -> Vec<String> {
    let b = script.as_bytes();
    let mut v = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'$' {
            let mut j = i + 1;
            if j < b.len() && b[j] == b'{' {
                j += 1;
            }
            let s = j;
            while j < b.len()
                && (b[j].is_ascii_uppercase() || b[j] == b'_' || b[j].is_ascii_digit())
            {
                j += 1;
            }
            if j > s {
                v.push(script[s..j].to_string());
            }
            i = j;
        } else {
            i += 1;
        }
    }
    v.sort();
    v.dedup();
    v
}

/// The value of the first line `key: value` (trimmed) in a YAML document.
fn yaml_field<'a>(doc: &'a str, key: &str) -> Option<&'a str> {
    doc.lines()
        .find_map(|l| l.trim().strip_prefix(&format!("{key}: ")))
        .map(str::trim)
}

#[test]
fn the_manifests_declare_consistent_shards() {
    let sb = std::fs::read_to_string(cluster("bank-build.sbatch")).unwrap();
    let array = sb
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --array=0-"))
        .expect("#SBATCH --array=0-(K-1)");
    let k_default = sb
        .lines()
        .find_map(|l| l.strip_prefix("K=${K:-"))
        .and_then(|v| v.strip_suffix('}'))
        .expect("K=${K:-..}");
    assert_eq!(
        array.trim().parse::<usize>().unwrap() + 1,
        k_default.parse::<usize>().unwrap(),
        "the default array size and the default K differ"
    );
    assert!(sb.contains("--shard \"$SLURM_ARRAY_TASK_ID/$K\""));
    let merge = std::fs::read_to_string(cluster("bank-merge.sbatch")).unwrap();
    assert!(merge.contains("placectl bank merge"));
    let submit = std::fs::read_to_string(cluster("submit-slurm.sh")).unwrap();
    assert!(submit.contains("--dependency=afterok:"));
    for f in ["bank-build.sbatch", "bank-merge.sbatch", "submit-slurm.sh"] {
        let o = Command::new("bash")
            .arg("-n")
            .arg(cluster(f))
            .output()
            .unwrap();
        ok(&o, &format!("bash -n {f}"));
    }

    let yaml = std::fs::read_to_string(cluster("bank-build-job.yaml")).unwrap();
    let docs: Vec<&str> = yaml.split("\n---\n").collect();
    let build = docs
        .iter()
        .find(|d| d.contains("name: placed-bank-build"))
        .expect("the build Job");
    let merge = docs
        .iter()
        .find(|d| d.contains("name: placed-bank-merge"))
        .expect("the merge Job");
    assert_eq!(yaml_field(build, "completionMode"), Some("Indexed"));
    let completions = yaml_field(build, "completions").unwrap();
    let parallelism: usize = yaml_field(build, "parallelism").unwrap().parse().unwrap();
    assert!(parallelism <= completions.parse().unwrap());
    for (doc, name) in [(build, "build"), (merge, "merge")] {
        let env = yaml_env(doc);
        assert_eq!(
            env.get("K").map(String::as_str),
            Some(completions),
            "the {name} Job's K is not the build Job's completions"
        );
        let scripts = yaml_scripts(doc);
        assert_eq!(scripts.len(), 1, "one script in the {name} Job");
        for v in shell_vars(&scripts[0]) {
            assert!(
                env.contains_key(&v) || v == "JOB_COMPLETION_INDEX",
                "the {name} Job's script uses ${v}, which its env does not set"
            );
        }
        assert!(scripts[0].contains("placectl bank"));
    }
    assert!(yaml_scripts(build)[0].contains("--shard \"$JOB_COMPLETION_INDEX/$K\""));
}

#[test]
fn slurm_and_kubernetes_scripts_build_the_same_bank_as_one_build() {
    let d = std::env::temp_dir().join(format!("placectl-bank-cluster-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let route = d.join("route");
    ok(
        &placectl(&[
            "dataset",
            "synth",
            "--out",
            route.to_str().unwrap(),
            "--frames-per-lap",
            "60",
            "--seed",
            "5",
        ]),
        "dataset synth",
    );
    let generic = d.join("generic.model");
    generic_model(&generic);
    let path = path_with(&bin_dir(&d));
    let settings = |out: &Path| -> Vec<(&'static str, String)> {
        vec![
            ("PATH", path.clone()),
            ("DATA", route.display().to_string()),
            ("LAPS", String::new()),
            ("LAP", "1".into()),
            ("N", "3".into()),
            ("PLACE", "time".into()),
            ("ROUNDS", "1".into()),
            ("GENERIC", generic.display().to_string()),
            ("OUT", out.display().to_string()),
            ("K", "2".into()),
            ("RAYON_NUM_THREADS", "2".into()),
            ("WAIT_SECONDS", "300".into()),
        ]
    };

    // One build.
    let single = d.join("single.bank");
    ok(
        &placectl(&[
            "bank",
            "build",
            "--data",
            route.to_str().unwrap(),
            "--n",
            "3",
            "--rounds",
            "1",
            "--generic",
            generic.to_str().unwrap(),
            "--out",
            single.to_str().unwrap(),
        ]),
        "bank build",
    );
    let reference = std::fs::read(&single).unwrap();

    // Slurm: the array script as tasks 0 and 1, then the merge script.
    let out = d.join("slurm");
    for task in 0..2 {
        let o = Command::new("bash")
            .arg(cluster("bank-build.sbatch"))
            .envs(settings(&out))
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_CPUS_PER_TASK", "2")
            .output()
            .unwrap();
        ok(&o, &format!("bank-build.sbatch task {task}"));
    }
    let o = Command::new("bash")
        .arg(cluster("bank-merge.sbatch"))
        .envs(settings(&out))
        .output()
        .unwrap();
    ok(&o, "bank-merge.sbatch");
    assert_eq!(
        std::fs::read(out.join("bank.bank")).unwrap(),
        reference,
        "the Slurm jobs' bank differs from a single build"
    );

    // Kubernetes: the Indexed Job's script with JOB_COMPLETION_INDEX 0 and 1, then the merge
    // Job's; the merge is started first, to show that it waits for the shards.
    let yaml = std::fs::read_to_string(cluster("bank-build-job.yaml")).unwrap();
    let docs: Vec<&str> = yaml.split("\n---\n").collect();
    let script = |name: &str| {
        let doc = docs.iter().find(|d| d.contains(name)).unwrap();
        yaml_scripts(doc).remove(0)
    };
    let (build, merge) = (
        script("name: placed-bank-build"),
        script("name: placed-bank-merge"),
    );
    let out = d.join("k8s");
    let merger = Command::new("sh")
        .arg("-c")
        .arg(&merge)
        .envs(settings(&out))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    for index in 0..2 {
        let o = Command::new("sh")
            .arg("-c")
            .arg(&build)
            .envs(settings(&out))
            .env("JOB_COMPLETION_INDEX", index.to_string())
            .output()
            .unwrap();
        ok(&o, &format!("the Indexed Job's script, index {index}"));
    }
    let o = merger.wait_with_output().unwrap();
    ok(&o, "the merge Job's script");
    assert_eq!(
        std::fs::read(out.join("bank.bank")).unwrap(),
        reference,
        "the Kubernetes jobs' bank differs from a single build"
    );
    std::fs::remove_dir_all(&d).unwrap();
}
