//! A real `redis-server` for the tests that need one (the Redis board, the work queue):
//! started on a free loopback port with an append-only file in a temp folder, stopped when
//! dropped. Without `redis-server` the tests skip with a message, except under a truthy
//! `CI`.

use super::in_ci;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn have_redis() -> bool {
    let found = Command::new("redis-server")
        .arg("--version")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        assert!(
            !in_ci(),
            "CI is set but redis-server is missing: run scripts/ensure-redis.sh"
        );
        eprintln!("skipping: redis-server not found (scripts/ensure-redis.sh installs it)");
    }
    found
}

pub fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-redis-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

/// A loopback port nobody listens on (the OS picks it).
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port()
}

/// A redis-server of this test, stopped by its PID when dropped.
pub struct Server {
    child: Option<Child>,
    pub port: u16,
    pub dir: PathBuf,
    password: Option<String>,
    /// Keep data over a restart (an append-only file); false: a restart forgets all.
    persist: bool,
}

impl Server {
    pub fn start(dir: &Path, password: Option<&str>) -> Server {
        let port = free_port();
        let mut s = Server {
            child: None,
            port,
            dir: dir.to_path_buf(),
            password: password.map(String::from),
            persist: true,
        };
        s.launch();
        s
    }

    /// A server that keeps nothing on disk: a restart comes back empty.
    pub fn start_volatile(dir: &Path) -> Server {
        let mut s = Server {
            child: None,
            port: free_port(),
            dir: dir.to_path_buf(),
            password: None,
            persist: false,
        };
        s.launch();
        s
    }

    pub fn launch(&mut self) {
        let mut c = Command::new("redis-server");
        c.args(["--bind", "127.0.0.1", "--port"])
            .arg(self.port.to_string())
            .arg("--dir")
            .arg(&self.dir)
            .args([
                "--appendonly",
                if self.persist { "yes" } else { "no" },
                "--appendfsync",
                "always",
                "--save",
                "",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        if let Some(p) = &self.password {
            c.args(["--requirepass", p]);
        }
        self.child = Some(c.spawn().expect("start redis-server"));
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            if let Ok(mut con) = redis::Client::open(self.url())
                .and_then(|c| c.get_connection_with_timeout(Duration::from_millis(200)))
                && redis::cmd("PING").query::<String>(&mut con).is_ok()
            {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("redis-server did not come up on port {}", self.port);
    }

    pub fn url(&self) -> String {
        match &self.password {
            Some(p) => format!("redis://:{p}@127.0.0.1:{}/", self.port),
            None => format!("redis://127.0.0.1:{}/", self.port),
        }
    }

    pub fn con(&self) -> redis::Connection {
        redis::Client::open(self.url())
            .and_then(|c| c.get_connection())
            .expect("test connection")
    }

    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The README's `ACL SETUSER {user} …` line (continued over `\` line ends) as the words
/// after `ACL`, with `>PASSWORD` replaced by `>{password}`.
pub fn readme_acl(user: &str, password: &str) -> Vec<String> {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("README.md");
    let start = format!("ACL SETUSER {user} ");
    let mut line = String::new();
    for l in readme
        .lines()
        .skip_while(|l| !l.trim_start().starts_with(&start))
    {
        let l = l.trim();
        match l.strip_suffix('\\') {
            Some(part) => line.push_str(part),
            None => {
                line.push_str(l);
                break;
            }
        }
        line.push(' ');
    }
    assert!(!line.is_empty(), "the README has no `{start}` line");
    line.split_whitespace()
        .skip(1) // ACL
        .map(|w| w.replace(">PASSWORD", &format!(">{password}")))
        .collect()
}
