#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    genmapping_fuzz::contain_dependency_panics();
    genmapping_fuzz::targets::ros_args(data)
});
