//! Command-line conventions shared by the `sitl` and `tools` binaries.
//!
//! Bad input exits with status 2 and one line on stderr naming the cause.

use clap::Parser;

/// Parses the command line; on a usage error prints one line and exits with status 2.
/// `--help` and `--version` print normally and exit 0.
pub fn parse_or_exit<T: Parser>() -> T {
    match T::try_parse() {
        Ok(cli) => cli,
        Err(e) => match e.kind() {
            clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion => {
                e.exit()
            }
            _ => {
                // clap's message spans lines (the missing arguments, usage, a hint): keep what
                // precedes the usage, joined into one line.
                let text = e.to_string();
                let message: Vec<&str> = text
                    .lines()
                    .take_while(|l| !l.starts_with("Usage:"))
                    .map(str::trim)
                    .filter(|l| {
                        !l.is_empty()
                            && !l.starts_with("tip:")
                            && !l.starts_with("For more information")
                    })
                    .collect();
                let line = if message.is_empty() {
                    "error: invalid arguments".to_string()
                } else {
                    message.join(" ")
                };
                eprintln!("{line}");
                std::process::exit(2)
            }
        },
    }
}

/// Prints `error: <message>` as one line and exits with status 2 (bad input).
pub fn exit_bad_input(message: &str) -> ! {
    eprintln!("error: {}", message.replace('\n', " "));
    std::process::exit(2)
}

/// Prints `error: <cause chain>` as one line and exits with status 1 (a run that failed).
pub fn exit_failure(error: &anyhow::Error) -> ! {
    eprintln!("error: {}", format!("{error:#}").replace('\n', " "));
    std::process::exit(1)
}

/// Parses `X,Y,Z` into three finite numbers.
pub fn parse_vec3(text: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z with three numbers, got '{text}'"));
    }
    let mut out = [0.0; 3];
    for (slot, p) in out.iter_mut().zip(&parts) {
        let v: f64 = p
            .parse()
            .map_err(|_| format!("'{p}' in '{text}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("'{p}' in '{text}' is not finite"));
        }
        *slot = v;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vec3_parses_and_rejects() {
        assert_eq!(parse_vec3("1, 2,3"), Ok([1.0, 2.0, 3.0]));
        assert!(parse_vec3("1,2").is_err());
        assert!(parse_vec3("1,x,3").is_err());
        assert!(parse_vec3("1,NaN,3").is_err());
        assert!(parse_vec3("1,inf,3").is_err());
    }
}
