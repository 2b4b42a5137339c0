"""The training recipe's command-line options, one set for `fsg train` and `fsg release`, and the
`TrainConfig` they give (so a released model can be trained with every option the shipped ones use)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the parser is built where torch is absent (the runtime image); the config imports it
    from .config import TrainConfig


def add_recipe_args(p) -> None:
    """Epochs, batch, learning rate and schedule, seed, split, early stopping, window, threads, time cap,
    autocast, the loss weights and the augmentation switches."""
    p.add_argument("--epochs", type=int, default=30, help="epoch limit of the run (all sessions together)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--val-fraction", type=float, default=0.1)
    p.add_argument("--patience", type=int, default=6, help="early stopping: epochs without val improvement")
    p.add_argument("--train-crop", type=int, default=160, help="training window (px) of the 300 px input")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--max-minutes", type=float, default=None,
                   help="time cap of this invocation: stop after the epoch that passes it (last.pt kept)")
    p.add_argument("--autocast", choices=("auto", "bf16", "fp32"), default="auto",
                   help="bf16 autocast or fp32; auto: bf16 where the CPU has AMX or AVX-512 bf16 (else it is "
                        "emulated, about 13x slower than fp32), a resumed run's own choice")
    p.add_argument("--no-bf16", action="store_true", help="= --autocast fp32")
    p.add_argument("--height-weight", type=float, default=1.0, help="weight of the height MSE in the loss (fsg)")
    p.add_argument("--no-doconv", action="store_true", help="train FSG with plain convolutions (A/B of DO-Conv)")
    p.add_argument("--filters", default=None, metavar="F0,F1,F2,F3",
                   help="the trunk's channel counts (GG-CNN2 layers 1-2, 3-4, the dilated 5-6, the upsampling "
                        "7-8); default the model's own (fsg 16,32,64,16; ggcnn2-* 16,16,32,16); recorded in the card")
    p.add_argument("--no-photometric", action="store_true",
                   help="geometric augmentation only (no colour, light, noise or depth disturbance)")
    p.add_argument("--lr-schedule", choices=("constant", "cosine"), default="constant",
                   help="cosine: anneal the learning rate to 5%% of --lr over --epochs")
    p.add_argument("--height-nll-weight", type=float, default=1.0,
                   help="weight of the height log-variance's Gaussian NLL (fsg)")
    p.add_argument("--height-loss-region", choices=("map", "grasps"), default="map",
                   help="average the height losses over the whole map (label 0 off the grasps; default) or "
                        "over the labelled grasp pixels only, where h* is read")
    p.add_argument("--glass-erase", type=float, default=0.0, metavar="P",
                   help="probability (0..1) that an augmented sample's transparent objects are erased from "
                        "its depth (inpainted from the table around them): clear glass the camera does not see")
    p.add_argument("--glass-erase-see-through", type=float, default=0.0, metavar="P",
                   help="probability (0..1) that an erased sample's glass is seen through rather than missing: "
                        "the patch keeps the sensor's depth texture (an active-stereo camera sees the table "
                        "through clear glass) instead of a filled hole's smoothness")
    p.add_argument("--glass-erase-height", choices=("learn", "skip"), default="learn",
                   help="the height loss of a sample whose glass was erased: learnt as for any sample (default), "
                        "or skipped (its grasp maps still learn): a height the depth no longer shows is not taught")
    p.add_argument("--rgb-drop", type=float, default=0.0, metavar="P",
                   help="probability (0..1) that an augmented sample's colour image is made one flat colour "
                        "(modality dropout: the network also learns to find objects from the depth alone)")
    p.add_argument("--rgb-norm", choices=("mean", "standardise"), default="mean",
                   help="the colour input: minus one global mean (GG-CNN), or standardised per crop (each "
                        "channel minus its mean, over one spread), recorded in the model card")
    p.add_argument("--init-from", default=None, metavar="CKPT",
                   help="fine-tune: start from this checkpoint's weights (an fsg train best.pt / last.pt of the "
                        "same model, colour normalisation and label scales; a fresh optimiser)")
    p.add_argument("--train-heads", default=None, metavar="H[,H...]",
                   help="train only these output heads (e.g. height,height_logvar), the trunk and the other "
                        "heads frozen: their outputs stay bit-identical")


def bf16_choice(args) -> bool | None:
    """--autocast / --no-bf16 -> TrainConfig.bf16 (None: auto, resolved by the trainer)."""
    if args.no_bf16 or args.autocast == "fp32":
        return False
    return True if args.autocast == "bf16" else None


def parse_filters(text: str | None) -> tuple[int, int, int, int] | None:
    """--filters 'F0,F1,F2,F3' -> a tuple (None: the model's own); ValueError naming the option."""
    if text is None:
        return None
    try:
        f = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"--filters: expected four integers F0,F1,F2,F3, got {text!r}") from None
    if len(f) != 4 or any(x < 1 or x > 512 for x in f):
        raise ValueError(f"--filters: expected four channel counts of 1..512, got {text!r}")
    return f


def config_from_args(args) -> TrainConfig:
    """The TrainConfig of `add_recipe_args`' options (and --model)."""
    from .config import TrainConfig

    return TrainConfig(model=args.model, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                       seed=args.seed, val_fraction=args.val_fraction, patience=args.patience,
                       train_crop=args.train_crop, threads=args.threads, bf16=bf16_choice(args),
                       max_minutes=args.max_minutes, height_loss_weight=args.height_weight,
                       height_nll_weight=args.height_nll_weight, lr_schedule=args.lr_schedule,
                       height_loss_region=args.height_loss_region, glass_erase_p=args.glass_erase,
                       glass_erase_see_through=args.glass_erase_see_through,
                       glass_erase_height=args.glass_erase_height,
                       rgb_drop_p=args.rgb_drop, rgb_norm=args.rgb_norm, doconv=False if args.no_doconv else None,
                       filters=parse_filters(getattr(args, "filters", None)),
                       photometric=not args.no_photometric, init_from=args.init_from, train_heads=args.train_heads)
