// With libtorch linked (the trainer), the binaries find its libraries through an rpath to
// $LIBTORCH/lib, so they run without LD_LIBRARY_PATH. DT_RPATH (not RUNPATH) so that
// libtorch_cpu.so's own dependencies are found there too.
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let linked = std::env::var_os("CARGO_FEATURE_TRAIN").is_some()
        || std::env::var("CARGO_PKG_NAME").as_deref() == Ok("train");
    if let (true, Some(lt)) = (linked, std::env::var_os("LIBTORCH")) {
        let lib = std::path::Path::new(&lt).join("lib");
        println!(
            "cargo:rustc-link-arg=-Wl,--disable-new-dtags,-rpath,{}",
            lib.display()
        );
    }
}
