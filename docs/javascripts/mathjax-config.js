// MathJax 3, served from the site itself (assets/mathjax, copied from the django-static-mathjax
// wheel by tools/mkdocs_hooks.py): no CDN, so math renders offline.
// Notebook cells write math as $...$ and $$...$$ (nbconvert leaves it in the page as text);
// only notebook content (.jupyter-wrapper) and pymdownx.arithmatex spans are typeset, so a
// dollar sign in the prose of the other pages stays a dollar sign.
window.MathJax = {
  tex: {
    inlineMath: [["$", "$"], ["\\(", "\\)"]],
    displayMath: [["$$", "$$"], ["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true,
  },
  options: {
    ignoreHtmlClass: "md-typeset",
    processHtmlClass: "jupyter-wrapper|arithmatex",
    menuOptions: { settings: { assistiveMml: false } },
  },
};
