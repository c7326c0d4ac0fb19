//! Bounded, deterministic structured fuzzing of the scenario parser and validator (issue 6,
//! part 4). Complements the proptest properties of `malformed.rs` (random text, random values
//! in a fixed skeleton) with mutations of the real, shipped scenario files: every
//! `config/*.yaml` is parsed into a YAML tree, and each case applies one to three mutations
//! (a value of another type, a huge or special number, a deleted, renamed or unknown key, a
//! sequence emptied, shortened, lengthened or repeated hundreds of times, a value wrapped in a
//! list or a map, deep nesting, unicode) to the tree or to its text (truncation, a deleted or
//! duplicated span, a stray YAML token, a re-indented line, a swapped line), plus a fixed list
//! of adversarial documents (alias bombs, 100 000-deep nesting, megabyte scalars, NUL, BOM,
//! several documents, tags, merge keys, duplicate keys, 2000 agents).
//!
//! Asserted for every case:
//! * `validate::load` does not panic (each case runs under `catch_unwind`, so one report lists
//!   every failing case with its seed and text);
//! * a parse error has a non-empty message that names a line (`at line L column C`), a byte
//!   position or a field (`agents[2].id: ...`, `` `radius` is not set``), unless it is about the
//!   first character of the file or the document as a whole (serde_yaml_ng prints no location
//!   for line 1 column 1: checked against its own error); a validation error names its field;
//! * an accepted scenario survives `to_yaml` and `load` again unchanged, its numbers are
//!   finite, and its first ticks run in the in-process simulator without a panic.
//!
//! The case count is `FORMATION_FUZZ_CASES` (default 4000) from seed `FORMATION_FUZZ_SEED`
//! (default 1): the same seed gives the same documents. The time of each case is measured and
//! printed (`--nocapture`), never asserted.

use formation_core::validate::load;
use formation_core::{Scenario, ScenarioFile};
use serde_yaml_ng::{Mapping, Number, Value};
use std::panic::AssertUnwindSafe;
use std::time::{Duration, Instant};

/// A small deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn chance(&mut self, p: f64) -> bool {
        ((self.next() >> 11) as f64 / (1u64 << 53) as f64) < p
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

fn seeds() -> Vec<(String, String)> {
    let dir = format!("{}/../config", env!("CARGO_MANIFEST_DIR"));
    let mut v: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    assert!(v.len() >= 5, "expected the shipped scenarios in {dir}");
    v
}

/// Every key of the format, for renames and near-typos.
const KEYS: &[&str] = &[
    "name",
    "description",
    "workspace",
    "radius",
    "obstacles",
    "center",
    "agent_defaults",
    "sensing_radius",
    "mass",
    "inertia",
    "k",
    "agents",
    "id",
    "position",
    "orientation",
    "edges",
    "i",
    "j",
    "p_des",
    "q_des",
    "controller",
    "kappa",
    "simulation",
    "t_final",
    "control_period",
    "physics_step",
    "tolerance",
    "gravity",
];

fn num(x: f64) -> Value {
    Value::Number(Number::from(x))
}

/// A value that is wrong in some way: another type, a special or extreme number, an odd string.
fn weird_value(r: &mut Rng) -> Value {
    match r.below(30) {
        0 => num(f64::NAN),
        1 => num(f64::INFINITY),
        2 => num(f64::NEG_INFINITY),
        3 => num(1e308),
        4 => num(-1e308),
        5 => num(f64::MAX),
        6 => num(5e-324),
        7 => num(-0.0),
        8 => num(0.0),
        9 => Value::Number(Number::from(u64::MAX)),
        10 => Value::Number(Number::from(i64::MIN)),
        11 => Value::Number(Number::from(-1i64)),
        12 => num(9007199254740993.0),
        13 => Value::Null,
        14 => Value::Bool(r.chance(0.5)),
        15 => Value::String(String::new()),
        16 => Value::String(
            r.pick(&[
                "pi/0",
                "0pi/0",
                "-pi/-0",
                "1e999 deg",
                "nan deg",
                "inf",
                "NaN",
                "π/4",
                "١٢",
                "3*pi/8*2",
                "pi/4 deg",
                "--pi",
                "99999999999999999999pi/3",
                "pi/99999999999999999999",
                "30 °",
                "\u{202e}pi/4",
                "🚀",
                "\u{0}",
                "1_000",
                "0x1F",
            ])
            .to_string(),
        ),
        17 => Value::String("x".repeat(10_000 + r.below(10_000))),
        18 => Value::Sequence(Vec::new()),
        19 => Value::Mapping(Mapping::new()),
        20 => Value::Sequence((0..1000).map(|k| num(k as f64)).collect()),
        21 => {
            let mut v = num(1.0);
            for _ in 0..(1 + r.below(60)) {
                v = Value::Sequence(vec![v]);
            }
            v
        }
        22 => {
            let mut m = Mapping::new();
            m.insert(Value::String("ü".into()), num(1.0));
            Value::Mapping(m)
        }
        23 => Value::Sequence(vec![num(1.0), num(2.0)]),
        24 => Value::Sequence(vec![num(1.0), num(2.0), num(3.0), num(4.0)]),
        25 => Value::String("1.0e-3".into()),
        26 => num(1e-300),
        27 => Value::Number(Number::from(1u64 << 53)),
        28 => num(-(r.below(1000) as f64) * 0.37),
        _ => num((r.next() % 100_000) as f64 * 1e-3 - 50.0),
    }
}

/// Paths to every node of the tree (a path is the list of child indices).
fn node_paths(v: &Value, path: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
    out.push(path.clone());
    match v {
        Value::Sequence(s) => {
            for (k, c) in s.iter().enumerate() {
                path.push(k);
                node_paths(c, path, out);
                path.pop();
            }
        }
        Value::Mapping(m) => {
            for (k, (_, c)) in m.iter().enumerate() {
                path.push(k);
                node_paths(c, path, out);
                path.pop();
            }
        }
        Value::Tagged(t) => {
            path.push(0);
            node_paths(&t.value, path, out);
            path.pop();
        }
        _ => {}
    }
}

fn node_at<'a>(v: &'a mut Value, path: &[usize]) -> &'a mut Value {
    let mut cur = v;
    for &k in path {
        cur = match cur {
            Value::Sequence(s) => &mut s[k],
            Value::Mapping(m) => m.iter_mut().nth(k).unwrap().1,
            Value::Tagged(t) => &mut t.value,
            _ => unreachable!(),
        };
    }
    cur
}

fn typo(r: &mut Rng, key: &str) -> String {
    let mut c: Vec<char> = key.chars().collect();
    match r.below(5) {
        0 if c.len() > 1 => {
            c.remove(r.below(c.len()));
        }
        1 => c.insert(r.below(c.len() + 1), *r.pick(&['_', 's', 'é', ' ', 'X'])),
        2 => return key.to_uppercase(),
        3 => return format!("{key}_{}", r.below(10)),
        _ => return (*r.pick(KEYS)).to_string(),
    }
    c.into_iter().collect()
}

/// One mutation of the tree.
fn mutate_tree(r: &mut Rng, root: &mut Value) -> String {
    let mut paths = Vec::new();
    node_paths(root, &mut Vec::new(), &mut paths);
    let path = r.pick(&paths).clone();
    let node = node_at(root, &path);
    match r.below(12) {
        0..=3 => {
            *node = weird_value(r);
            format!("value at {path:?} replaced")
        }
        4 => match node {
            Value::Mapping(m) if !m.is_empty() => {
                let k = m.iter().nth(r.below(m.len())).unwrap().0.clone();
                m.remove(&k);
                format!("key {k:?} deleted at {path:?}")
            }
            _ => "no-op".into(),
        },
        5 => match node {
            Value::Mapping(m) => {
                let base = *r.pick(KEYS);
                let key = typo(r, base);
                m.insert(Value::String(key.clone()), weird_value(r));
                format!("key {key:?} added at {path:?}")
            }
            _ => "no-op".into(),
        },
        6 => match node {
            Value::Mapping(m) if !m.is_empty() => {
                let (k, v) = m
                    .iter()
                    .nth(r.below(m.len()))
                    .map(|(k, v)| (k.clone(), v.clone()))
                    .unwrap();
                m.remove(&k);
                let new = typo(r, k.as_str().unwrap_or("k"));
                m.insert(Value::String(new.clone()), v);
                format!("key {k:?} renamed {new:?} at {path:?}")
            }
            _ => "no-op".into(),
        },
        7 => match node {
            Value::Sequence(s) if !s.is_empty() => {
                match r.below(4) {
                    0 => s.clear(),
                    1 => {
                        s.remove(r.below(s.len()));
                    }
                    2 => {
                        let e = s[r.below(s.len())].clone();
                        s.push(e);
                    }
                    _ => {
                        let e = s[r.below(s.len())].clone();
                        let times = 50 + r.below(300);
                        s.extend(std::iter::repeat_n(e, times));
                    }
                }
                format!("sequence at {path:?} resized")
            }
            _ => "no-op".into(),
        },
        8 => {
            let inner = std::mem::take(node);
            *node = if r.chance(0.5) {
                Value::Sequence(vec![inner])
            } else {
                let mut m = Mapping::new();
                m.insert(Value::String(r.pick(KEYS).to_string()), inner);
                Value::Mapping(m)
            };
            format!("value at {path:?} wrapped")
        }
        9 => {
            if let Value::Sequence(s) = node {
                if let Some(first) = s.first().cloned() {
                    *node = first;
                }
            }
            format!("sequence at {path:?} unwrapped")
        }
        10 => {
            if let Value::Number(n) = node {
                let x = n.as_f64().unwrap_or(1.0);
                let f = *r.pick(&[1e300, -1.0, 1e-300, 1e6, 0.0, 1.0 + 1e-15, 1e20]);
                *node = num(x * f);
            }
            format!("number at {path:?} scaled")
        }
        _ => {
            if let Value::Number(n) = node {
                *node = Value::String(format!("{n}"));
            } else if let Value::String(s) = node {
                *node = Value::String(format!("{s}{}", r.pick(&["é", "\u{301}", " ", "\t", "🙂"])));
            }
            format!("scalar at {path:?} retyped")
        }
    }
}

/// Stray tokens for text mutations.
const TOKENS: &[&str] = &[
    ": ",
    "- ",
    "{",
    "}",
    "[",
    "]",
    ",",
    "&a ",
    "*a",
    "*undefined",
    "!!binary ",
    "!!float ",
    "!!str ",
    "!Agent ",
    "? ",
    "|\n",
    ">\n",
    "# ",
    "\t",
    "\r\n",
    "%YAML 1.2\n---\n",
    "---\n",
    "...\n",
    "<<: *a\n",
    "\u{feff}",
    "\u{0}",
    "'",
    "\"",
    "\\",
    "1e400",
    "0x7FFFFFFFFFFFFFFFFFFF",
    ".NaN",
    "~",
    "🚀",
    "ÿ",
];

fn char_boundary(t: &str, mut at: usize) -> usize {
    at = at.min(t.len());
    while !t.is_char_boundary(at) {
        at -= 1;
    }
    at
}

/// One mutation of the text.
fn mutate_text(r: &mut Rng, t: &mut String) -> String {
    if t.is_empty() {
        let tok = *r.pick(TOKENS);
        t.push_str(tok);
        return "token into empty text".into();
    }
    let at = char_boundary(t, r.below(t.len() + 1));
    match r.below(7) {
        0 => {
            t.truncate(at);
            format!("truncated at {at}")
        }
        1 => {
            let end = char_boundary(t, at + 1 + r.below(80));
            t.replace_range(at..end, "");
            format!("deleted {at}..{end}")
        }
        2 => {
            let end = char_boundary(t, at + 1 + r.below(80));
            let span = t[at..end].to_string();
            t.insert_str(end, &span);
            format!("duplicated {at}..{end}")
        }
        3 => {
            let tok = *r.pick(TOKENS);
            t.insert_str(at, tok);
            format!("inserted {tok:?} at {at}")
        }
        4 => {
            let mut lines: Vec<String> = t.lines().map(str::to_string).collect();
            let k = r.below(lines.len());
            if r.chance(0.5) {
                lines[k] = format!("{}{}", " ".repeat(1 + r.below(4)), lines[k]);
            } else {
                lines[k] = lines[k].trim_start().to_string();
            }
            *t = lines.join("\n");
            format!("re-indented line {k}")
        }
        5 => {
            let mut lines: Vec<String> = t.lines().map(str::to_string).collect();
            let (a, b) = (r.below(lines.len()), r.below(lines.len()));
            lines.swap(a, b);
            *t = lines.join("\n");
            format!("swapped lines {a} and {b}")
        }
        _ => {
            // A digit run replaced by something numeric-looking and extreme.
            let bytes = t.as_bytes();
            let digits: Vec<usize> = (0..bytes.len())
                .filter(|&k| {
                    bytes[k].is_ascii_digit() && (k == 0 || !bytes[k - 1].is_ascii_digit())
                })
                .collect();
            if digits.is_empty() {
                return "no-op".into();
            }
            let s = *r.pick(&digits);
            let mut e = s;
            while e < bytes.len() && bytes[e].is_ascii_digit() {
                e += 1;
            }
            let rep = match r.below(6) {
                0 => "9".repeat(400),
                1 => "1e400".to_string(),
                2 => "0o17".to_string(),
                3 => "1_000".to_string(),
                4 => "+.5".to_string(),
                _ => "1e-400".to_string(),
            };
            t.replace_range(s..e, &rep);
            format!("digits at {s} -> {}", &rep[..rep.len().min(8)])
        }
    }
}

/// Hand-made hostile documents, checked once each.
fn adversarial(paper: &str) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = vec![
        ("empty".into(), String::new()),
        ("only a comment".into(), "# nothing\n".into()),
        ("null".into(), "~\n".into()),
        ("a number".into(), "42\n".into()),
        ("a list".into(), "[]\n".into()),
        ("a string".into(), "\"paper\"\n".into()),
        ("NUL bytes".into(), "\u{0}\u{0}\u{0}".into()),
        ("BOM then paper".into(), format!("\u{feff}{paper}")),
        ("two documents".into(), format!("{paper}\n---\n{paper}")),
        ("document end marker".into(), format!("{paper}\n...\n")),
        ("duplicate key".into(), format!("name: twice\n{paper}")),
        ("tagged root".into(), format!("!Scenario\n{paper}")),
        (
            "merge key".into(),
            paper.replacen(
                "agent_defaults:",
                "base: &d {radius: 0.25}\nagent_defaults:\n  <<: *d\n ",
                1,
            ),
        ),
        ("deep sequence".into(), "[".repeat(100_000)),
        // Parse time grows like depth^2.3 here (libyaml's flow-level bookkeeping): 5 000 levels
        // take ~0.1 s, 40 000 (160 kB) 6.6 s, 100 000 (400 kB) 71 s; see
        // `nesting_depth_parse_time` and docs/faults.md. Kept to 5 000 in CI.
        ("deep mapping".into(), "{a: ".repeat(5_000)),
        (
            "deep block nesting".into(),
            (0..5000)
                .map(|k| format!("{}a:\n", " ".repeat(k)))
                .collect(),
        ),
        (
            "megabyte scalar".into(),
            format!("name: {}\n", "x".repeat(1 << 20)),
        ),
        ("megabyte of newlines".into(), "\n".repeat(1 << 20)),
        ("CRLF line ends".into(), paper.replace('\n', "\r\n")),
        ("tabs for indentation".into(), paper.replace("  ", "\t")),
        ("undefined alias".into(), format!("{paper}\nextra: *nope\n")),
    ];
    // Alias bomb: 10 levels of 10 references each (10^10 nodes if expanded).
    let mut bomb = String::from("a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n");
    for k in 1..10 {
        let p = k - 1;
        bomb += &format!("a{k}: &a{k} [{}]\n", vec![format!("*a{p}"); 10].join(", "));
    }
    v.push(("alias bomb".into(), bomb.clone()));
    v.push((
        "alias bomb inside a scenario".into(),
        format!("{bomb}{}", paper.replacen("name: paper", "name: *a9", 1)),
    ));
    // 2000 agents in a line (valid geometry, chain edges): how long does validation take?
    let n = 2000;
    let mut big = String::from(
        "name: big\nworkspace: {radius: 100000.0}\nobstacles: []\n\
         agent_defaults: {radius: 0.25, sensing_radius: 5.0}\nagents:\n",
    );
    for k in 0..n {
        big += &format!("  - {{id: {}, position: [{}.0, 0, 0]}}\n", k + 1, 3 * k);
    }
    big += "edges:\n";
    for k in 1..n {
        big += &format!("  - {{i: {k}, j: {}, p_des: [-3, 0, 0]}}\n", k + 1);
    }
    big += "simulation: {t_final: 1.0, control_period: 0.01, physics_step: 0.001}\n";
    v.push((format!("{n} agents in a chain"), big));
    v
}

/// Does a parse error say where: a line (`at line L column C`), a byte position (`at
/// position N`), a field of the format by name (`` missing field `agents` ``) or a field path
/// (`agents[2].id: ...`)?
fn names_a_place(msg: &str) -> bool {
    let numbered = |word: &str| {
        msg.split(word)
            .skip(1)
            .any(|rest| rest.starts_with(|c: char| c.is_ascii_digit()))
    };
    let body = msg.split_once(": ").map(|x| x.1).unwrap_or(msg);
    let field_path = KEYS.iter().any(|k| {
        [":", "[", "."]
            .iter()
            .any(|sep| body.starts_with(&format!("{k}{sep}")))
    });
    let field_named = msg.contains('`') && KEYS.iter().any(|k| msg.contains(&format!("`{k}`")))
        || msg.starts_with("fuzz.yaml: unknown field `")
        || msg.starts_with("fuzz.yaml: duplicate field `");
    numbered("line ") || numbered("position ") || field_path || field_named
}

/// A parse error that names no place must be about the very first character of the file or
/// the document as a whole (its root is not a mapping, it holds several documents):
/// serde_yaml_ng prints no location for a mark at line 1 column 1 (`error.rs`: "if
/// mark.line() != 0 || mark.column() != 0"). Checked on serde_yaml_ng's own error for the same
/// text. `formation check` reports these as they are (exit 2); docs/faults.md lists them as a
/// known weakness of the messages ("expected struct ScenarioFile", no line).
fn at_start_or_whole_document(text: &str) -> bool {
    match serde_yaml_ng::from_str::<ScenarioFile>(text) {
        Err(e) => e.location().is_none_or(|l| l.index() == 0),
        Ok(_) => false,
    }
}

/// Checks one document; returns a problem, if any.
fn check(text: &str) -> Result<Outcome, String> {
    let r = std::panic::catch_unwind(AssertUnwindSafe(|| load(text, "fuzz.yaml")));
    let got = match r {
        Err(p) => {
            let what = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            return Err(format!("load panicked: {what}"));
        }
        Ok(g) => g,
    };
    match got {
        Err(e) => {
            let msg = e.to_string();
            if msg.trim().is_empty() || msg.trim() == "fuzz.yaml:" {
                return Err("parse error with an empty message".into());
            }
            if names_a_place(&msg) {
                Ok(Outcome::ParseError)
            } else if at_start_or_whole_document(text) {
                Ok(Outcome::WholeDocument)
            } else {
                Err(format!("parse error names no line and no field: {msg}"))
            }
        }
        Ok((s, report)) => {
            for f in &report.findings {
                if f.field.trim().is_empty() || f.message.trim().is_empty() {
                    return Err(format!("finding without field or message: {f}"));
                }
            }
            let _ = report.to_string();
            if !report.is_ok() {
                return Ok(Outcome::Invalid);
            }
            accepted(&s)?;
            Ok(Outcome::Accepted)
        }
    }
}

/// An accepted scenario: finite, round-trips through YAML, and runs its first ticks.
fn accepted(s: &Scenario) -> Result<(), String> {
    let finite = s.workspace_radius.is_finite()
        && s.t_final.is_finite()
        && s.control_period.is_finite()
        && s.physics_step.is_finite()
        && s.kappa.is_finite()
        && s.agents.iter().all(|a| {
            a.p0.iter().chain(a.q0.iter()).all(|x| x.is_finite())
                && a.radius.is_finite()
                && a.sensing_radius.is_finite()
                && a.mass.is_finite()
                && a.k.is_finite()
        });
    if !finite {
        return Err(format!(
            "accepted a scenario with a non-finite number: {s:?}"
        ));
    }
    let yaml = s.to_yaml();
    match load(&yaml, "roundtrip.yaml") {
        Ok((back, r)) if back == *s && r.is_ok() => {}
        Ok((_, r)) => {
            return Err(format!(
                "to_yaml round trip changed the scenario or its report: {r}"
            ))
        }
        Err(e) => return Err(format!("to_yaml output does not load: {e}")),
    }
    if s.agents.len() <= 64 {
        let r = std::panic::catch_unwind(AssertUnwindSafe(|| {
            let mut w = formation_core::World::new(s).without_recording();
            for _ in 0..3 {
                if w.done() {
                    break;
                }
                let u = formation_core::sim::controls(&w);
                if w.step(&u).is_err() {
                    break;
                }
            }
        }));
        if r.is_err() {
            return Err("the in-process simulator panicked on an accepted scenario".into());
        }
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    ParseError,
    Invalid,
    Accepted,
    WholeDocument,
}

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn fuzz_scenario_parser_and_validator() {
    let cases = env_or("FORMATION_FUZZ_CASES", 4000) as usize;
    let seed = env_or("FORMATION_FUZZ_SEED", 1);
    let seeds = seeds();
    let paper = &seeds.iter().find(|(n, _)| n == "paper.yaml").unwrap().1;
    let trees: Vec<Value> = seeds
        .iter()
        .map(|(n, t)| serde_yaml_ng::from_str(t).unwrap_or_else(|e| panic!("{n}: {e}")))
        .collect();
    // Silence the default panic message of caught panics (they are reported below).
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut failures = Vec::new();
    let mut counts = [0usize; 4];
    let mut times: Vec<(Duration, String)> = Vec::new();
    let mut run = |label: String, text: String, failures: &mut Vec<String>| {
        let t0 = Instant::now();
        let r = check(&text);
        let dt = t0.elapsed();
        times.push((dt, label.clone()));
        match r {
            Ok(o) => counts[o as usize] += 1,
            Err(p) => {
                let shown: String = text.chars().take(600).collect();
                failures.push(format!(
                    "{label}: {p}\n--- text (first 600 chars)\n{shown}\n---"
                ));
            }
        }
    };
    for (name, text) in adversarial(paper) {
        run(format!("adversarial `{name}`"), text, &mut failures);
    }
    for (name, text) in &seeds {
        run(
            format!("seed {name} unmodified"),
            text.clone(),
            &mut failures,
        );
    }
    let mut r = Rng::new(seed);
    for case in 0..cases {
        let k = r.below(seeds.len());
        let mut how = Vec::new();
        let text = if r.chance(0.7) {
            let mut tree = trees[k].clone();
            for _ in 0..(1 + r.below(3)) {
                how.push(mutate_tree(&mut r, &mut tree));
            }
            let mut t = serde_yaml_ng::to_string(&tree).unwrap();
            if r.chance(0.2) {
                how.push(mutate_text(&mut r, &mut t));
            }
            t
        } else {
            let mut t = seeds[k].1.clone();
            for _ in 0..(1 + r.below(3)) {
                how.push(mutate_text(&mut r, &mut t));
            }
            t
        };
        run(
            format!(
                "case {case} (seed {seed}, from {}: {})",
                seeds[k].0,
                how.join("; ")
            ),
            text,
            &mut failures,
        );
    }
    std::panic::set_hook(hook);
    times.sort();
    let total: Duration = times.iter().map(|t| t.0).sum();
    let n = times.len();
    let p99 = times[n * 99 / 100].0;
    let slowest: Vec<String> = times
        .iter()
        .rev()
        .take(3)
        .map(|(d, l)| format!("{:.1} ms {}", d.as_secs_f64() * 1e3, &l[..l.len().min(90)]))
        .collect();
    eprintln!(
        "fuzz: {n} documents ({cases} generated from seed {seed}) in {:.2} s: {} parse errors \
         naming a line or a field, {} whole-document parse errors without a location, {} rejected \
         by validation, {} accepted; per case median {:.3} ms, p99 {:.3} ms; slowest: {}",
        total.as_secs_f64(),
        counts[0],
        counts[3],
        counts[1],
        counts[2],
        times[n / 2].0.as_secs_f64() * 1e3,
        p99.as_secs_f64() * 1e3,
        slowest.join(" | ")
    );
    // Every outcome is exercised, so the generator is not stuck on one of them.
    assert!(counts[..3].iter().all(|&c| c > 0), "outcomes {counts:?}");
    assert!(
        failures.is_empty(),
        "{} of {n} documents failed:\n\n{}",
        failures.len(),
        failures.join("\n\n")
    );
}

/// By hand: how parse time grows with the nesting depth of an unclosed flow collection
/// (`cargo test --release -p formation_core --test fuzz -- --ignored --nocapture nesting`).
#[test]
#[ignore]
fn nesting_depth_parse_time() {
    for unit in ["[", "{a: ", "- "] {
        for depth in [1_000, 2_000, 5_000, 10_000, 20_000, 40_000] {
            let text = if unit == "- " {
                (0..depth)
                    .map(|k| format!("{}- \n", " ".repeat(k)))
                    .collect()
            } else {
                unit.repeat(depth)
            };
            let t0 = Instant::now();
            let r = load(&text, "deep.yaml");
            let dt = t0.elapsed();
            let msg = match r {
                Err(e) => e.to_string(),
                Ok(_) => "accepted".into(),
            };
            eprintln!(
                "{unit:?} x {depth:>6} ({:>7} bytes): {:>9.1} ms  {}",
                text.len(),
                dt.as_secs_f64() * 1e3,
                &msg[..msg.len().min(100)]
            );
        }
    }
}

/// Every hand-made hostile document has a stated outcome, not only "no panic": what the row of
/// docs/faults.md (rows 39-43) says happens to it.
#[test]
fn each_adversarial_document_has_its_expected_outcome() {
    use Outcome::*;
    let seeds = seeds();
    let paper = &seeds.iter().find(|(n, _)| n == "paper.yaml").unwrap().1;
    let got: Vec<(String, Result<Outcome, String>)> = adversarial(paper)
        .into_iter()
        .map(|(name, text)| (name, check(&text)))
        .collect();
    // Parse errors name a line or a field; WholeDocument ones are about the document as a
    // whole (its root is not a mapping, several documents), the known weakness of row 40.
    let expected = [
        ("empty", ParseError),
        ("only a comment", ParseError),
        ("null", WholeDocument),
        ("a number", WholeDocument),
        ("a list", WholeDocument),
        ("a string", WholeDocument),
        ("NUL bytes", WholeDocument),
        ("BOM then paper", Accepted),
        ("two documents", WholeDocument),
        ("document end marker", Accepted),
        ("duplicate key", ParseError),
        ("tagged root", Accepted),
        ("merge key", ParseError),
        ("deep sequence", ParseError),
        ("deep mapping", ParseError),
        ("deep block nesting", ParseError),
        ("megabyte scalar", ParseError),
        ("megabyte of newlines", ParseError),
        ("CRLF line ends", Accepted),
        ("tabs for indentation", ParseError),
        ("undefined alias", ParseError),
        ("alias bomb", ParseError),
        ("alias bomb inside a scenario", ParseError),
        ("2000 agents in a chain", Accepted),
    ];
    assert_eq!(
        got.len(),
        expected.len(),
        "a document without an expected outcome"
    );
    for ((name, o), (want_name, want)) in got.iter().zip(expected) {
        assert_eq!(name, want_name);
        assert_eq!(o.as_ref(), Ok(&want), "adversarial `{name}`");
    }
}
