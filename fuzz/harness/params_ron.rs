//! Fuzz target `params_ron`: [`SimParams::from_ron`] on any text. Parameters that read must
//! be valid and write RON that reads back to the same values.

#![allow(dead_code)]

use bevy_mudcrack::SimParams;

/// The target's body: the bytes as UTF-8 (lossily, so every input reaches the parser).
pub fn run(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    match SimParams::from_ron(&text) {
        Ok(params) => {
            params
                .validate()
                .expect("from_ron returns valid parameters");
            let again = SimParams::from_ron(&params.to_ron()).expect("to_ron reads back");
            assert!(
                again.to_ron() == params.to_ron(),
                "RON round trip changed the parameters"
            );
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}
