use super::*;
use crate::agent::TargetUpdate;
use crate::nn::Network;
use crate::replay::{PriorityRule, WeightNorm};
use crate::sharing::{ReceivedPriority, ShareMethod};

const BASE: &str = r#"
name = "t"
seed = 1
trials = 3
[env]
id = "CartPole-v0"
[goal]
window = 10
bound = 199
max_episodes = 1000
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 20000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 4000
"#;

fn err(extra: &str) -> String {
    match Experiment::parse(&format!("{BASE}{extra}")) {
        Ok(_) => panic!("accepted: {extra}"),
        Err(e) => e.to_string(),
    }
}

fn with(key_line: &str, section: &str) -> String {
    // Replaces a line in BASE to build a bad config.
    let key = key_line.split('=').next().unwrap_or("").trim();
    let mut out = String::new();
    let mut in_section = section.is_empty();
    for line in BASE.lines() {
        if line.starts_with('[') {
            in_section = line == format!("[{section}]");
        }
        if in_section && line.split('=').next().map(str::trim) == Some(key) {
            out.push_str(key_line);
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    match Experiment::parse(&out) {
        Ok(_) => panic!("accepted: {key_line}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn base_resolves_with_defaults() {
    let e = Experiment::parse(BASE).unwrap();
    assert_eq!(e.variants.len(), 1);
    let v = &e.variants[0];
    assert_eq!(v.name, "default");
    assert_eq!(v.env.max_episode_steps, Some(200));
    assert_eq!(
        v.agent
            .get::<crate::agent::DqnConfig>()
            .expect("dqn")
            .target_update,
        TargetUpdate::Soft { tau: 0.005 }
    );
    assert!(
        !v.agent
            .get::<crate::agent::DqnConfig>()
            .expect("dqn")
            .timeout_is_terminal
            && v.init_weights == InitWeights::Independent
            && v.agent
                .get::<crate::agent::DqnConfig>()
                .expect("dqn")
                .double
    );
    assert_eq!((v.agents, v.sharing.method), (1, ShareMethod::None));
}

#[test]
fn compat_preset_sets_quirks_and_explicit_keys_win() {
    let e = Experiment::parse(&format!(
        "{BASE}\n[[variants]]\nname = \"a\"\ncompat = \"fasterrl\"\nagent.prioritized = true\n\
         [[variants]]\nname = \"b\"\ncompat = \"fasterrl\"\nagent.timeout_is_terminal = false\n"
    ))
    .unwrap();
    let a = &e.variants[0];
    assert!(
        a.agent
            .get::<crate::agent::DqnConfig>()
            .expect("dqn")
            .timeout_is_terminal
            && a.init_weights == InitWeights::SameEverywhere
    );
    let per = a
        .agent
        .get::<crate::agent::DqnConfig>()
        .expect("dqn")
        .per
        .as_ref()
        .unwrap();
    assert_eq!(per.priority, PriorityRule::WeightedSquaredTd);
    assert!(!per.beta_cap);
    assert_eq!(per.weight_norm, WeightNorm::BatchMax);
    assert!(
        !e.variants[1]
            .agent
            .get::<crate::agent::DqnConfig>()
            .expect("dqn")
            .timeout_is_terminal
    );
    assert_eq!(e.variants[1].index, 1);
}

#[test]
fn unknown_keys_are_rejected_with_their_path() {
    let m = err("\n[[variants]]\nname = \"x\"\nagent.lrr = 3\n");
    assert!(m.contains("agent") && m.contains("lrr"), "{m}");
    let m = err("\nfoo = 1\n");
    assert!(m.contains("foo"), "{m}");
}

#[test]
fn wrong_types_are_rejected_with_their_path() {
    let m = with("lr = \"fast\"", "agent");
    assert!(m.contains("agent.lr"), "{m}");
    let m = with("id = \"Pong\"", "env");
    assert!(m.contains("env.id") && m.contains("Pong"), "{m}");
}

#[test]
fn out_of_range_values_name_key_value_and_rule() {
    for (line, section, key) in [
        ("lr = -0.1", "agent", "agent.lr"),
        ("lr = 0.0", "agent", "agent.lr"),
        ("gamma = 1.5", "agent", "agent.gamma"),
        ("batch_size = 0", "agent", "agent.batch_size"),
        ("buffer_size = 16", "agent", "agent.buffer_size"),
        ("window = 2000", "goal", "goal.window"),
        ("eps_final = 2.0", "agent", "agent.eps_final"),
        ("hidden = []", "agent", "agent.hidden"),
    ] {
        let m = with(line, section);
        let value = line.split('=').nth(1).unwrap().trim();
        assert!(m.contains(key), "{line}: {m}");
        assert!(m.contains(value.trim_end_matches(".0")), "{line}: {m}");
        assert!(m.contains("allowed"), "{line}: {m}");
    }
    let m = with("trials = 0", "");
    assert!(m.contains("trials") && m.contains('0'), "{m}");
}

#[test]
fn hidden_sizes_belong_to_the_mlp_only() {
    let cnn = BASE
        .replace("CartPole-v0", "FindTheGoal")
        .replace("hidden = [16, 8]", "network = \"small_cnn\"");
    let e = Experiment::parse(&cnn).unwrap();
    assert_eq!(
        e.variants[0]
            .agent
            .get::<crate::agent::DqnConfig>()
            .expect("dqn")
            .network,
        Network::SmallCnn
    );
    // The room's episodes end at the original mission's 1000-command quota by default.
    assert_eq!(e.variants[0].env.max_episode_steps, Some(1000));
    let m = match Experiment::parse(&cnn.replace("[agent]", "[agent]\nhidden = [512]")) {
        Ok(_) => panic!("hidden sizes accepted for a CNN"),
        Err(e) => e.to_string(),
    };
    assert!(m.contains("agent.hidden") && m.contains("mlp"), "{m}");
    let m = match Experiment::parse(&BASE.replace("hidden = [16, 8]\n", "")) {
        Ok(_) => panic!("an MLP without hidden sizes accepted"),
        Err(e) => e.to_string(),
    };
    assert!(m.contains("agent.hidden"), "{m}");
}

#[test]
fn sharing_section_resolves_and_validates() {
    let e = Experiment::parse(&format!(
        "{BASE}\n[[variants]]\nname = \"f\"\nagents = 2\ncompat = \"fasterrl\"\n\
         sharing.method = \"focused\"\nsharing.tilings = 5\n"
    ))
    .unwrap();
    let s = &e.variants[0].sharing;
    assert_eq!(
        (s.method, s.kappa, s.zeta, s.tile_offsets.len()),
        (ShareMethod::Focused, 128, 10, 5)
    );
    assert_eq!(s.bins, vec![10; 4]);
    assert!(s.completion_lag && s.fasterrl_draws && s.received_priority == ReceivedPriority::Max);
    let m = err("\n[[variants]]\nname = \"p\"\nsharing.method = \"prioritized\"\n");
    assert!(
        m.contains("sharing.method") && m.contains("agent.prioritized"),
        "{m}"
    );
    let m =
        err("\n[[variants]]\nname = \"p\"\nsharing.method = \"focused\"\nsharing.tilings = 7\n");
    assert!(m.contains("sharing.tilings") && m.contains('7'), "{m}");
    let m =
        err("\n[[variants]]\nname = \"p\"\nsharing.method = \"focused\"\nsharing.bins = [3, 3]\n");
    assert!(m.contains("sharing.bins"), "{m}");
    let m = err("\n[[variants]]\nname = \"p\"\nagents = 65\n");
    assert!(m.contains("agents") && m.contains("65"), "{m}");
    let m = err("\n[[variants]]\nname = \"p\"\nbaseline = \"nope\"\n");
    assert!(m.contains("baseline") && m.contains("nope"), "{m}");
    let m = err("\n[[variants]]\nname = \"p\"\nsharing.method = \"telepathy\"\n");
    assert!(m.contains("sharing.method"), "{m}");
}

#[test]
fn duplicate_variant_names_are_rejected() {
    let m = err("\n[[variants]]\nname = \"x\"\n[[variants]]\nname = \"x\"\n");
    assert!(m.contains("twice"), "{m}");
}

#[test]
fn json_is_accepted() {
    let e = Experiment::parse(BASE).unwrap();
    let dir = std::env::temp_dir().join(format!("maces-json-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("e.json");
    let json = r#"{"name":"t","seed":1,"trials":3,"env":{"id":"CartPole-v0"},
        "goal":{"window":10,"bound":199,"max_episodes":1000},
        "agent":{"hidden":[16,8],"lr":0.001,"gamma":0.99,"batch_size":32,"buffer_size":20000,
                 "eps_start":1.0,"eps_final":0.0,"eps_decay_frames":4000}}"#;
    std::fs::write(&p, json).unwrap();
    let j = Experiment::load(&p).unwrap();
    assert_eq!(j, e);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn resolved_config_written_out_parses_back_to_itself() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("experiments folder") {
        let path = entry.expect("entry").path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let exp = Experiment::load(&path).expect("shipped config");
        let text = exp.to_toml().expect("written");
        let back = Experiment::parse(&text)
            .unwrap_or_else(|e| panic!("{}: written config refused: {e}\n{text}", path.display()));
        assert!(back == exp, "{}: written config differs", path.display());
        n += 1;
    }
    assert!(n >= 8, "every shipped config was checked ({n})");
}

#[test]
fn the_room_layout_belongs_to_find_the_goal_and_round_trips() {
    let room = BASE
        .replace("CartPole-v0", "FindTheGoal")
        .replace("hidden = [16, 8]", "network = \"small_cnn\"")
        .replace("[env]", "[env]\nlayout = \"classroom\"");
    let e = Experiment::parse(&room).unwrap();
    assert_eq!(
        e.variants[0].env.layout,
        Some(crate::env::Layout::Classroom)
    );
    let back = Experiment::parse(&e.to_toml().unwrap()).unwrap();
    assert_eq!(back, e);
    let m = match Experiment::parse(&BASE.replace("[env]", "[env]\nlayout = \"classroom\"")) {
        Ok(_) => panic!("a layout accepted for CartPole"),
        Err(e) => e.to_string(),
    };
    assert!(m.contains("env.layout") && m.contains("FindTheGoal"), "{m}");
    let m = match Experiment::parse(&room.replace("\"classroom\"", "\"maze\"")) {
        Ok(_) => panic!("an unknown layout accepted"),
        Err(e) => e.to_string(),
    };
    assert!(m.contains("layout"), "{m}");
}

#[test]
fn names_starting_with_a_dot_are_refused() {
    for bad in [".git", "...", ".", "..", ".hidden"] {
        let text = BASE.replace("name = \"t\"", &format!("name = \"{bad}\""));
        let e = Experiment::parse(&text).expect_err(bad).to_string();
        assert!(e.contains("not starting with '.'"), "{bad}: {e}");
        let v = format!("{BASE}[[variants]]\nname = \"{bad}\"\n");
        assert!(Experiment::parse(&v).is_err(), "variant {bad}");
    }
    let ok = BASE.replace("name = \"t\"", "name = \"v1.2-final\"");
    assert!(
        Experiment::parse(&ok).is_ok(),
        "a dot inside a name is fine"
    );
}

#[test]
fn devices_folders_and_huge_files_are_refused_before_reading() {
    for p in ["/dev/zero", "/dev/urandom", "/tmp"] {
        let e = Experiment::load(std::path::Path::new(p))
            .expect_err(p)
            .to_string();
        assert!(e.contains("not a regular file"), "{p}: {e}");
    }
    let big = std::env::temp_dir().join(format!("maces-big-{}.toml", std::process::id()));
    let f = std::fs::File::create(&big).expect("create");
    f.set_len(MAX_CONFIG_BYTES + 1).expect("sparse file");
    let e = Experiment::load(&big).expect_err("too big").to_string();
    std::fs::remove_file(&big).ok();
    assert!(e.contains("at most"), "{e}");
}

#[test]
fn a_syntax_error_on_a_long_line_is_quoted_short() {
    let long = format!("{BASE}\nbad = [{}", "1, ".repeat(100_000));
    let e = Experiment::parse(&long).expect_err("syntax error");
    let chain = format!(
        "{e}: {}",
        std::error::Error::source(&e)
            .map(|s| s.to_string())
            .unwrap_or_default()
    );
    assert!(chain.len() < 2_000, "{} bytes of message", chain.len());
    assert!(chain.contains("more characters"), "{chain}");
}

#[test]
fn dqn_options_resolve_write_out_and_are_checked_by_key() {
    let extra =
        "loss = \"huber\"\ndueling = true\nlr_schedule = \"linear\"\nschedule_steps = 50000\n";
    let text = BASE.replace(
        "eps_decay_frames = 4000\n",
        &format!("eps_decay_frames = 4000\n{extra}"),
    );
    let exp = Experiment::parse(&text).expect("options");
    let a = exp.variants[0]
        .agent
        .get::<crate::agent::DqnConfig>()
        .expect("dqn");
    assert_eq!(a.loss, crate::agent::TdLoss::Huber);
    assert!(a.dueling);
    assert_eq!(a.lr_schedule, crate::agent::Schedule::Linear);
    assert_eq!(a.schedule_steps, Some(50_000));
    let back = Experiment::parse(&exp.to_toml().expect("written")).expect("parses back");
    assert!(back == exp, "written config differs");
    // Defaults: MSE, no dueling head, a constant rate.
    let plain = Experiment::parse(BASE).expect("base");
    let p = plain.variants[0]
        .agent
        .get::<crate::agent::DqnConfig>()
        .expect("dqn");
    assert_eq!(p.loss, crate::agent::TdLoss::Mse);
    assert!(!p.dueling && p.lr_schedule == crate::agent::Schedule::Constant);
    for (bad, key) in [
        ("loss = \"l1\"\n", "agent.loss"),
        ("dueling = 1\n", "agent.dueling"),
        ("lr_schedule = \"linear\"\n", "agent.schedule_steps"),
        ("schedule_steps = 100\n", "agent.schedule_steps"),
        (
            "lr_schedule = \"linear\"\nschedule_steps = 0\n",
            "agent.schedule_steps",
        ),
    ] {
        let text = BASE.replace(
            "eps_decay_frames = 4000\n",
            &format!("eps_decay_frames = 4000\n{bad}"),
        );
        let e = Experiment::parse(&text).expect_err(bad).to_string();
        assert!(e.contains(key), "{bad}: {e}");
    }
}

#[test]
fn the_sb3_preset_gives_a2c_stable_baselines3_defaults_and_refuses_other_learners() {
    let a2c = "name = \"t\"\nseed = 1\ntrials = 1\nalgorithm = \"a2c\"\ncompat = \"sb3\"\n\
               [env]\nid = \"CartPole-v1\"\n[goal]\nwindow = 10\nbound = 475\nmax_episodes = 10\n";
    let exp = Experiment::parse(a2c).expect("a2c with the sb3 preset");
    let p = exp.variants[0]
        .agent
        .get::<crate::agent::PgConfig>()
        .expect("pg");
    assert_eq!(p.optimizer, crate::nn::OptimizerKind::Rmsprop);
    assert_eq!((p.rms_alpha, p.rms_eps, p.lr), (0.99, 1e-5, 7e-4));
    assert_eq!(p.activation, crate::nn::Activation::Tanh);
    assert!(p.ortho_init && !p.normalize);
    assert_eq!(
        (p.n_steps, p.gae_lambda, p.max_grad_norm),
        (5, 1.0, Some(0.5))
    );
    assert_eq!(p.hidden, vec![64, 64]);
    let back = Experiment::parse(&exp.to_toml().expect("written")).expect("parses back");
    assert!(back == exp, "written config differs");
    // A key the user gives wins; Adam keeps Adam's keys.
    let adam = a2c.replace("[env]", "[agent]\noptimizer = \"adam\"\nlr = 1e-3\n[env]");
    let exp = Experiment::parse(&adam).expect("adam");
    let p = exp.variants[0]
        .agent
        .get::<crate::agent::PgConfig>()
        .expect("pg");
    assert_eq!((p.optimizer, p.lr), (crate::nn::OptimizerKind::Adam, 1e-3));
    assert_eq!(p.activation, crate::nn::Activation::Tanh);
    // Other learners have no such preset.
    let dqn = BASE.replace("trials = 3\n", "trials = 3\ncompat = \"sb3\"\n");
    let e2 = Experiment::parse(&dqn).expect_err("dqn").to_string();
    assert!(e2.contains("sb3") && e2.contains("dqn"), "{e2}");
    // RMSprop's keys belong to RMSprop, Adam's to Adam.
    let bad = a2c.replace("[env]", "[agent]\nadam_eps = 1e-8\n[env]");
    let e = Experiment::parse(&bad)
        .expect_err("adam_eps with rmsprop")
        .to_string();
    assert!(e.contains("agent.adam_eps") && e.contains("adam"), "{e}");
    let bad = a2c.replace("[env]", "[agent]\nrms_alpha = 1.0\n[env]");
    let e = Experiment::parse(&bad).expect_err("alpha 1").to_string();
    assert!(e.contains("agent.rms_alpha"), "{e}");
    let bad = a2c.replace("[env]", "[agent]\ngae_lambda = 1.5\n[env]");
    let e = Experiment::parse(&bad).expect_err("λ > 1").to_string();
    assert!(e.contains("agent.gae_lambda"), "{e}");
}
