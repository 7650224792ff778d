# orthoblend: `make demo` runs the main job on the embedded sample, `make test` runs every test.
# Both install what they need (the Rust build, a Python venv with the reference C3D readers, the
# npm glTF clients, and Debian's Blender when run as root).

CARGO ?= cargo
PYTHON ?= python3
VENV := tests/venv
BIN := target/release/orthoblend
DEMO := target/demo

.PHONY: all build demo images test test-deps blender chromium lint bench bench-studio fuzz sample clean

all: build

build:
	$(CARGO) build --release --locked

demo: build
	@mkdir -p $(DEMO)
	$(BIN) inspect samples/take.c3d
	$(BIN) convert samples/take.c3d $(DEMO)/take_stabilized.trc --layout samples/layout.toml --stabilize
	$(BIN) convert $(DEMO)/take_stabilized.trc $(DEMO)/take_stabilized.csv
	$(BIN) analyze --mocap samples/take.c3d --layout samples/layout.toml
	$(BIN) build --mocap samples/take.c3d --mesh samples/face.obj --layout samples/layout.toml -o samples/face.glb --report $(DEMO)/build.json --preview samples/face_blendshapes.png
	$(BIN) preview samples/face.glb --time 2.5 -o samples/face_preview.png
	$(BIN) plot samples/face.glb -o samples/face_weights.png
	$(BIN) vat samples/face.glb -o $(DEMO)/face_vat.exr --rate 30 --normals
	$(BIN) build --mocap samples/take.c3d --rig samples/rig.glb --layout samples/layout.toml -o $(DEMO)/rigged.glb --smooth --report $(DEMO)/rig.json
	@echo
	@echo "demo: the sample take with head motion removed is in $(DEMO)/take_stabilized.trc and .csv"
	@echo "demo: the blendshape model of the sample is reported above (orthoblend analyze)"
	@echo "demo: samples/face.glb is the asset: 30 orthogonal morph targets playing the take (animation 'take');"
	@echo "demo:   open it in Blender (File > Import > glTF 2.0) or any glTF viewer; the build report is $(DEMO)/build.json"
	@echo "demo: pictures: samples/face_blendshapes.png (every blendshape at -2, 0, +2 sigma), samples/face_preview.png"
	@echo "demo:   (the face at 2.5 s with its markers), samples/face_weights.png (the weight curves)"
	@echo "demo: a vertex animation texture at 30 Hz: $(DEMO)/face_vat.exr, $(DEMO)/face_vat_normals.exr, $(DEMO)/face_vat.json"
	@echo "demo: the sample's own rig (samples/rig.glb, 15 named shapes) driven by the take: $(DEMO)/rigged.glb (docs/rig.md)"
	@echo "demo: the sample itself (face.obj, rig.glb, layout.toml, take.c3d, take.trc, truth.bin) is in samples/"
	@echo "demo: edit the asset in a browser, with live propagation: $(BIN) studio samples/face.glb"
	@echo
	@echo "demo: the binary is $(BIN); to run it as plain 'orthoblend' (as the README writes it):"
	@echo "demo:   cargo install --locked --path .     (into ~/.cargo/bin), or"
	@echo "demo:   export PATH=\"$$PWD/target/release:\$$PATH\""

$(VENV)/.installed: tests/requirements.txt
	$(PYTHON) -m venv $(VENV)
	@echo "installing the reference C3D readers into $(VENV) (pip)"
	$(VENV)/bin/pip install --disable-pip-version-check --progress-bar off -r tests/requirements.txt
	touch $@

tests/clients/node_modules/.installed: tests/clients/package.json tests/clients/package-lock.json
	@echo "installing the glTF clients, playwright-core and ESLint into tests/clients (npm ci, pinned)"
	cd tests/clients && npm ci --no-audit --no-fund
	touch $@

# Blender for the import-edit-export round trip: Debian's package, installed when missing and
# make runs as root (otherwise the Blender tests print a notice and skip).
blender:
	@if command -v blender >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing Blender and python3-numpy (Debian packages) for the round-trip tests"; \
		(apt-get update -q || true) && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends blender python3-numpy; \
	else echo "notice: blender is not installed and make is not root; the Blender round trip will be skipped"; fi

# Chromium for the studio's browser tests: Debian's package, installed when missing and make runs
# as root (otherwise those tests print a notice and skip); playwright-core drives it.
chromium:
	@if [ -x /usr/bin/chromium ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing Chromium (Debian package) for the studio's browser tests"; \
		(apt-get update -q || true) && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium; \
	else echo "notice: chromium is not installed and make is not root; the studio's browser tests will be skipped"; fi

test-deps: $(VENV)/.installed tests/clients/node_modules/.installed blender chromium

ESLINT := tests/clients/node_modules/.bin/eslint --config tests/clients/eslint.config.mjs

lint: tests/clients/node_modules/.installed
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets --locked -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --no-deps --locked
	$(CARGO) clippy --lib --no-default-features --locked -- -D warnings
	@if $(CARGO) tree -p orthoblend --no-default-features -e normal --locked | grep -qE ' (clap|indicatif|anyhow) v'; then \
		echo "the library without its default features pulls in the command line's dependencies"; exit 1; fi
	$(CARGO) clippy --manifest-path fuzz/Cargo.toml --target-dir target --all-targets --locked -- -D warnings
	$(ESLINT) src/studio/web tests/clients/*.mjs

# Every test, then a summary of what passed and what was skipped for want of ../shared, a client
# or a browser (the list in target/skipped-tests.txt).
test: test-deps lint
	CARGO=$(CARGO) tests/run

# Coverage-guided fuzzing of every parser and command entry point (libFuzzer on the stable
# toolchain; FUZZ_SECONDS per target, twelve targets, and on to FUZZ_RUNS executions within
# FUZZ_MAX_SECONDS for the slow ones): findings in target/fuzz/artifacts/, the
# executions and coverage of the run in target/fuzz/stats.txt. See docs/reliability.md.
FUZZ_SECONDS ?= 300
fuzz:
	fuzz/run $(FUZZ_SECONDS)

# Speed and memory figures for docs/performance.md (paper-scale takes, written to target/bench).
bench:
	$(CARGO) bench --locked --bench mocap
	$(CARGO) bench --locked --bench model
	$(CARGO) bench --locked --bench mesh
	$(CARGO) bench --locked --bench build
	$(CARGO) bench --locked --bench roundtrip
	$(CARGO) bench --locked --bench render
	$(CARGO) bench --locked --bench rig
	$(CARGO) bench --locked --bench commands
	$(CARGO) run --release --locked --example memory
	$(MAKE) --no-print-directory bench-studio

# The studio's slider-to-frame latency in headless Chromium (50 slider moves on the sample).
bench-studio: build tests/clients/node_modules/.installed chromium
	@mkdir -p target/bench/studio
	$(BIN) -q build --mocap samples/take.c3d --mesh samples/face.obj --layout samples/layout.toml -o target/bench/studio/face.glb
	node tests/clients/studio_browser.mjs --latency 50 $(BIN) target/bench/studio/face.glb
	node tests/clients/studio_browser.mjs --latency 50 --propagate $(BIN) target/bench/studio/face.glb
	node tests/clients/studio_browser.mjs --playback 4 $(BIN) target/bench/studio/face.glb
	@if [ -f $(ICT) ]; then \
		$(BIN) -q build --mocap samples/take.c3d --mesh $(ICT) --layout docs/ict-layout.toml -o target/bench/studio/ict.glb && \
		node tests/clients/studio_browser.mjs --latency 50 --propagate $(BIN) target/bench/studio/ict.glb && \
		node tests/clients/studio_browser.mjs --playback 4 $(BIN) target/bench/studio/ict.glb; \
	else echo "notice: $(ICT) is missing (../shared): the ICT head's latency and playback are not measured"; fi

# The pictures in docs/images (committed; README and docs/method.md show them): the sample's
# blendshapes, a frame, an edit with and without propagation (the paper's figures 6 to 9), the
# edited weight curves over the original, and the layout suggested from the take alone.
IMG := target/images
ICT_DIR := ../shared/data/meshes/ict-facekit
ICT := $(ICT_DIR)/generic_neutral_mesh.obj
images: build tests/clients/node_modules/.installed chromium
	@mkdir -p $(IMG) docs/images
	$(BIN) -q build --mocap samples/take.c3d --mesh samples/face.obj --layout samples/layout.toml -o $(IMG)/face.glb
	$(BIN) -q preview $(IMG)/face.glb --blendshapes --size 1152x1440 -o docs/images/blendshapes.png
	$(BIN) -q preview $(IMG)/face.glb --time 2.5 -o docs/images/frame.png --size 768x900
	$(BIN) -q edit $(IMG)/face.glb -o $(IMG)/edited.glb --set 'jaw_1=3@2.0..3.0'
	$(BIN) -q edit $(IMG)/face.glb -o $(IMG)/propagated.glb --set 'jaw_1=3@2.0..3.0' --propagate --estimator conditional
	$(BIN) -q edit $(IMG)/face.glb -o $(IMG)/constrained.glb --set 'jaw_1=3@2.0..3.0' --propagate --estimator conditional --constrain lower_lip
	$(BIN) -q preview $(IMG)/face.glb --compare $(IMG)/edited.glb --compare $(IMG)/propagated.glb --compare $(IMG)/constrained.glb --time 2.5 --size 1600x560 --captions 'original,edit: jaw_1 = 3,propagated,lower lip locked' -o docs/images/edit.png
	$(BIN) -q plot $(IMG)/propagated.glb --compare $(IMG)/face.glb --region lower_lip -o docs/images/weights.png
	$(BIN) -q build --mocap samples/take.c3d --mesh samples/face.obj -o $(IMG)/suggested.glb
	$(BIN) -q preview $(IMG)/suggested.glb --regions --size 900x1000 -o docs/images/suggested.png
	@mkdir -p $(IMG)/studio
	node tests/clients/studio_browser.mjs $(BIN) $(IMG)/face.glb $(IMG)/studio
	cp $(IMG)/studio/page.png docs/images/studio.png
	@echo "images: wrote docs/images/blendshapes.png, frame.png, edit.png, weights.png, suggested.png, studio.png"
	@if [ -f $(ICT) ]; then \
		$(BIN) -q build --mocap samples/take.c3d --mesh $(ICT) --layout docs/ict-layout.toml --deform fpd -o $(IMG)/ict_fpd.glb && \
		$(BIN) -q build --mocap samples/take.c3d --mesh $(ICT) --layout docs/ict-layout.toml -o $(IMG)/ict.glb && \
		$(BIN) -q preview $(IMG)/ict_fpd.glb --compare $(IMG)/ict.glb --time 1.0 --size 1400x820 --captions 'feature-point falloff,biharmonic' -o docs/images/deformation.png && \
		$(BIN) -q build --mocap samples/take.c3d --mesh $(ICT_DIR)/identities/identity-seed11.obj --layout docs/ict-layout.toml -o $(IMG)/ict11.glb && \
		$(BIN) -q preview $(IMG)/face.glb --compare $(IMG)/ict.glb --compare $(IMG)/ict11.glb --time 2.5 --size 1500x640 --captions 'the actor (the sample face),ICT generic head,ICT identity seed 11' -o docs/images/character.png && \
		echo "images: wrote docs/images/deformation.png (the ICT head, both deformations) and character.png (the take on two characters)" && \
		$(BIN) -q build --mocap samples/take.c3d --rig ../shared/data/rigs/ict-facekit-arkit.glb --layout docs/ict-layout.toml --smooth -o $(IMG)/ict_rig.glb && \
		$(BIN) -q preview $(IMG)/ict.glb --compare $(IMG)/ict_rig.glb --time 7.7 --size 1400x820 --captions 'orthoblend region PCA (30 targets),the ICT ARKit rig (53 shapes)' -o docs/images/rig.png && \
		$(BIN) -q plot $(IMG)/ict_rig.glb --region mouth -o docs/images/rig_weights.png && \
		echo "images: wrote docs/images/rig.png (the take on the ICT head as PCA targets and on its ARKit rig) and rig_weights.png"; \
	else echo "notice: $(ICT) is absent; docs/images/deformation.png is left as it is"; fi

# Regenerate the committed sample (tests check that samples/ is what this writes).
sample: build
	$(BIN) sample --out samples

clean:
	$(CARGO) clean
	rm -rf $(VENV) tests/clients/node_modules
