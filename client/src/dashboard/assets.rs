//! The pages and their assets, built into the binary: the dashboard needs no files beside
//! it and the page needs no network. uPlot is vendored as its release build
//! (web/VENDORED.md says which, web/uPlot.LICENSE its licence).

/// The overview page.
pub const OVERVIEW: &str = include_str!("web/overview.html");
/// The axis page (the axis is the last part of its path).
pub const AXIS: &str = include_str!("web/axis.html");

const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";
const TEXT: &str = "text/plain; charset=utf-8";

/// `/assets/<name>`: (content type, body).
const FILES: [(&str, &str, &str); 7] = [
    (
        "uPlot.iife.min.js",
        JS,
        include_str!("web/uPlot.iife.min.js"),
    ),
    ("uPlot.min.css", CSS, include_str!("web/uPlot.min.css")),
    ("uPlot.LICENSE", TEXT, include_str!("web/uPlot.LICENSE")),
    ("dashboard.css", CSS, include_str!("web/dashboard.css")),
    ("common.js", JS, include_str!("web/common.js")),
    ("overview.js", JS, include_str!("web/overview.js")),
    ("axis.js", JS, include_str!("web/axis.js")),
];

/// The asset of this name.
pub fn find(name: &str) -> Option<(&'static str, &'static str)> {
    FILES
        .iter()
        .find(|(file, _, _)| *file == name)
        .map(|(_, content_type, body)| (*content_type, *body))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_asset_a_page_names_is_served_and_nothing_else() {
        for page in [OVERVIEW, AXIS] {
            for (at, _) in page.match_indices("/assets/") {
                let name: String = page[at + "/assets/".len()..]
                    .chars()
                    .take_while(|c| !matches!(c, '"' | '\'' | ' ' | '>'))
                    .collect();
                assert!(find(&name).is_some(), "a page names /assets/{name}");
            }
        }
        assert_eq!(find("../Cargo.toml"), None);
        assert_eq!(find("VENDORED.md"), None);
        assert!(find("uPlot.LICENSE").unwrap().1.contains("MIT"));
    }
}
