//! `somnav-bridge`: the link between this host's iceoryx2 domain and the other hosts of one
//! graph ([`somnav_bridge::main`]).

fn main() -> std::process::ExitCode {
    somnav_bridge::main()
}
