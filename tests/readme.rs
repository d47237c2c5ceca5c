//! The README's code that rustdoc cannot compile headless is kept in examples, which CI builds:
//! the README must show that code as it is.

/// The "Adding it to a game" block is `examples/first_game.rs`, whole (compiled with the
/// `render` feature by CI's lints of every feature).
#[test]
fn the_readme_shows_the_first_game_example_as_it_is() {
    let readme = include_str!("../README.md").replace("\r\n", "\n");
    let example = include_str!("../examples/first_game.rs").replace("\r\n", "\n");
    let block = format!("```rust,ignore\n{example}```\n");
    assert!(
        readme.contains(&block),
        "README.md's \"Adding it to a game\" block differs from examples/first_game.rs"
    );
}
