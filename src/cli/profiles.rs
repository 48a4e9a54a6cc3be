//! `quell profiles`: every profile `--profile NAME` can reach, where it is and what rig it
//! describes, in the order the names are looked up.

use clap::Args;
use serde::Serialize;

use super::table::Table;
use super::terminal::shown;
use super::{Failure, emit, json};
use quell::profile::{Listed, list, search_dirs};

#[derive(Debug, Args)]
pub struct ProfilesArgs {
    /// Print one JSON document instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Report {
    /// The directories searched, in order, before the built-in profiles.
    searched: Vec<String>,
    profiles: Vec<Listed>,
}

pub fn run(args: &ProfilesArgs) -> Result<(), Failure> {
    let report = Report {
        searched: search_dirs()
            .iter()
            .map(|d| d.display().to_string())
            .collect(),
        profiles: list(),
    };
    emit(&if args.json {
        json(&report)?
    } else {
        render(&report)
    })
}

fn render(r: &Report) -> String {
    let mut t = Table::new(["name", "rig", "where"]);
    for p in &r.profiles {
        let mut place = shown(&p.location);
        if !p.used {
            place += " (hidden by the one above)";
        }
        let kind = p.kind.clone().unwrap_or_else(|| "invalid".into());
        t.row([shown(&p.name), kind, place]);
    }
    let mut out = t.render();
    for p in r.profiles.iter().filter(|p| p.error.is_some()) {
        let e = p.error.as_deref().unwrap_or_default();
        out += &format!("{}\n", super::terminal::message(e));
    }
    out += &format!(
        "searched {}, then the built-in profiles\n",
        r.searched
            .iter()
            .map(|d| shown(d))
            .collect::<Vec<_>>()
            .join(", ")
    );
    out
}
