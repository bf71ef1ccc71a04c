//! `lcmgen [--root PATH] [--fingerprints] DIR`: print the Rust for every
//! `.lcm` file in DIR, or each type's fingerprint.

fn main() {
    let mut args = std::env::args().skip(1);
    let mut root = "crate".to_string();
    let mut fingerprints = false;
    let mut dir = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--root" => root = args.next().unwrap_or_else(|| usage()),
            "--fingerprints" => fingerprints = true,
            "-h" | "--help" => usage(),
            _ => dir = Some(a),
        }
    }
    let dir = dir.unwrap_or_else(|| usage());
    let result = lcmgen::parse_dir(std::path::Path::new(&dir)).and_then(|structs| {
        if fingerprints {
            let all = structs.iter().map(|s| (s.full_name(), s.clone())).collect();
            for s in &structs {
                println!(
                    "{} {:#018x}",
                    s.full_name(),
                    lcmgen::hash::fingerprint(&s.full_name(), &all)?
                );
            }
            Ok(())
        } else {
            lcmgen::rust::generate(&structs, &root).map(|code| print!("{code}"))
        }
    });
    if let Err(e) = result {
        eprintln!("lcmgen: {e}");
        std::process::exit(1);
    }
}

fn usage() -> ! {
    eprintln!("usage: lcmgen [--root PATH] [--fingerprints] DIR");
    std::process::exit(2);
}
