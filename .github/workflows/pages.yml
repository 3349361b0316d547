# Publish the course site to GitHub Pages on every push to main (or by hand: Actions → Run).
# It builds the site exactly as `make docs` does (strict, offline, notebooks never executed)
# and publishes the folder site/. tests/test_docs_site.py checks that this file builds with
# `make docs` and uploads the folder mkdocs.yml writes. Enable Pages once in the repository's
# settings: Pages → Build and deployment → Source: GitHub Actions.
name: Publish the course site

on:
  push:
    branches: [main]
  workflow_dispatch:

permissions:
  contents: read
  pages: write
  id-token: write

concurrency:
  group: pages
  cancel-in-progress: true

jobs:
  build:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Build the site
        run: make docs PYTHON=python3.11
      - uses: actions/upload-pages-artifact@v3
        with:
          path: site
  deploy:
    needs: build
    runs-on: ubuntu-latest
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - id: deployment
        uses: actions/deploy-pages@v4
